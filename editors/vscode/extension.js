// The fsmlang extension: starts `fsmlang lsp` (diagnostics, hover, definitions, references,
// completion, symbols, formatting) for .fsm files. Highlighting comes from the TextMate grammar.
"use strict";

const vscode = require("vscode");
const { LanguageClient, TransportKind } = require("vscode-languageclient/node");

let client;

function activate(context) {
  const [command, ...args] = vscode.workspace
    .getConfiguration("fsmlang")
    .get("server.command", ["fsmlang", "lsp"]);
  const server = { command, args, transport: TransportKind.stdio };
  client = new LanguageClient(
    "fsmlang",
    "fsmlang",
    { run: server, debug: server },
    {
      documentSelector: [{ scheme: "file", language: "fsm" }],
      synchronize: { fileEvents: vscode.workspace.createFileSystemWatcher("**/*.fsm") },
    },
  );
  context.subscriptions.push(client);
  return client.start();
}

function deactivate() {
  return client ? client.stop() : undefined;
}

module.exports = { activate, deactivate };
