"""spec-lsp, the language server of `.spec` files: the checker's diagnostics as you type, and
document symbols, hover, definitions, references and completion from the spec's own names.

It imports the compiler and pygls, never the runtime's simulators (docs/editors.md).
"""
