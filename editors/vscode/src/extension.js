// The VS Code client of `cellc lsp`: starts the server for `.cell` files and restarts
// it when the path setting changes. Bundled by esbuild into dist/extension.js.
"use strict";

const vscode = require("vscode");
const { LanguageClient, TransportKind } = require("vscode-languageclient/node");

let client;

function serverPath() {
  return vscode.workspace.getConfiguration("cell").get("server.path") || "cellc";
}

async function start(context) {
  const command = serverPath();
  const run = { command, args: ["lsp"], transport: TransportKind.stdio };
  client = new LanguageClient(
    "cellc",
    "cellc language server",
    { run, debug: run },
    {
      documentSelector: [{ language: "cell" }],
      outputChannelName: "cellc",
    }
  );
  try {
    await client.start();
  } catch (e) {
    vscode.window.showErrorMessage(
      `Could not start \`${command} lsp\` (${e.message || e}). Set "cell.server.path" to the cellc binary.`
    );
  }
}

async function activate(context) {
  await start(context);
  context.subscriptions.push(
    vscode.workspace.onDidChangeConfiguration(async (e) => {
      if (e.affectsConfiguration("cell.server.path")) {
        if (client) {
          await client.stop();
        }
        await start(context);
      }
    }),
    vscode.commands.registerCommand("cell.restartServer", async () => {
      if (client) {
        await client.stop();
      }
      await start(context);
    })
  );
}

async function deactivate() {
  if (client) {
    await client.stop();
  }
}

module.exports = { activate, deactivate };
