"""Editor support: the language server (``fsmlang lsp``), the Pygments lexer and the TextMate
grammar. Only the server needs pygls; nothing here imports the runtime."""
