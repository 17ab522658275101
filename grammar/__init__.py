"""The Lark grammar of the specification language, shipped as package data (``espec.lark``)."""
