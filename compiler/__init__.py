"""The specification compiler: grammar -> parse tree -> AST -> checked model -> generated modules.

Pipeline, one module per stage:
``parser`` (Lark, syntax errors) -> ``build_ast`` (immutable AST with spans) ->
``check`` (declarations, links, types and frames, the i -> i+1 rule) -> ``model`` (checked model) ->
``codegen`` (Jinja2 templates, returns strings) -> ``cli`` (the only place that writes files).
"""

__version__ = "0.1.0"
