#!/usr/bin/env bash
# Build the VS Code extension (editors/vscode) into a .vsix: installs its npm packages
# from the lock file (vscode-languageclient; esbuild and @vscode/vsce to build), bundles
# src/extension.js with esbuild, packages with vsce, and checks what came out: the
# bundle loads (against a stand-in for the editor's `vscode` module) and exports
# activate/deactivate, and the .vsix holds the manifest, the bundle and the grammar.
# CI runs this (.ci/run), so the extension cannot rot.
# Output: editors/vscode/dist/cell-language.vsix
set -euo pipefail
cd "$(dirname "$0")/vscode"

if ! command -v npm >/dev/null; then
    echo "editors/build-vscode.sh: installing nodejs and npm with apt-get" >&2
    sudo=""
    [ "$(id -u)" -ne 0 ] && sudo="sudo"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq nodejs npm >/dev/null
fi
npm ci --no-audit --no-fund --loglevel=error
npm run --silent package

node -e '
const Module = require("module");
const load = Module._load;
Module._load = function (name, ...rest) {
  if (name === "vscode") {
    // Anything: every property, call and `new` gives the stand-in again.
    const any = new Proxy(function () {}, {
      get: (_, p) => (p === Symbol.toPrimitive ? () => "" : p === "then" ? undefined : any),
      apply: () => any,
      construct: () => any,
    });
    return any;
  }
  return load.call(this, name, ...rest);
};
let ext;
try {
  ext = require("./dist/extension.js");
} catch (e) {
  console.error("dist/extension.js does not load: " + String(e).slice(0, 300));
  process.exit(1);
}
for (const f of ["activate", "deactivate"]) {
  if (typeof ext[f] !== "function") {
    console.error("dist/extension.js does not export " + f);
    process.exit(1);
  }
}
'
python3 - <<'PY'
import json, zipfile
z = zipfile.ZipFile("dist/cell-language.vsix")
names = set(z.namelist())
for want in ["extension/package.json", "extension/dist/extension.js",
             "extension/syntaxes/cell.tmLanguage.json", "extension/language-configuration.json"]:
    assert want in names, f"{want} missing from the .vsix: {sorted(names)}"
manifest = json.loads(z.read("extension/package.json"))
assert manifest["main"] == "./dist/extension.js"
assert "cell.server.path" in manifest["contributes"]["configuration"]["properties"]
assert not any(n.startswith("extension/node_modules/") for n in names), "node_modules packaged"
print("editors/build-vscode.sh: built editors/vscode/dist/cell-language.vsix (%d files)" % len(names))
PY
