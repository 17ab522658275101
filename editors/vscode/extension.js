'use strict';
// Starts spec-lsp (easpec's language server, installed with easpec) over stdio for .spec files.
// Highlighting needs none of this: it comes from syntaxes/easpec.tmLanguage.json alone.
const vscode = require('vscode');
const { LanguageClient, TransportKind } = require('vscode-languageclient/node');

let client;

function activate() {
  const config = vscode.workspace.getConfiguration('easpec');
  const server = {
    command: config.get('server.command', 'spec-lsp'),
    args: config.get('server.args', []),
    transport: TransportKind.stdio,
  };
  client = new LanguageClient('easpec', 'easpec (spec-lsp)', { run: server, debug: server }, {
    documentSelector: [{ scheme: 'file', language: 'easpec' }],
  });
  client.start().catch((error) => {
    vscode.window.showWarningMessage(
      `easpec: could not start ${server.command} (${error.message}); highlighting still works. ` +
      'Install easpec with its lsp extra, or set easpec.server.command.');
  });
}

function deactivate() {
  return client ? client.stop() : undefined;
}

module.exports = { activate, deactivate };
