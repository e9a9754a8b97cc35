//! A real editor as the client: headless Neovim (Debian's `neovim` package, which
//! `scripts/test` installs when it is missing) opens an example with an error through
//! its built-in LSP client and `cellc lsp`, must receive the diagnostic, then asks for a
//! hover and a definition. The Lua script writes a transcript, which the test checks
//! and prints (`cargo test -p cellc-cli --test nvim -- --nocapture` shows it).
//!
//! Without `nvim` on the `PATH` (or at `CELLC_NVIM`) the test fails, unless
//! `CELLC_SKIP_NVIM=1` says to skip it (and it says so).

use std::path::PathBuf;
use std::process::Command;

/// Works with Neovim 0.7 (Debian 12's) and later: `vim.lsp.start_client` and
/// `buf_attach_client` rather than the newer `vim.lsp.start`.
const SCRIPT: &str = r#"
local out = {}
local function say(s) table.insert(out, s) end
local function finish()
  vim.fn.writefile(out, os.getenv("CELL_OUT"))
  vim.cmd("qa!")
end
local ok, err = pcall(function()
  vim.cmd("edit " .. vim.fn.fnameescape(os.getenv("CELL_FILE")))
  local buf = vim.api.nvim_get_current_buf()
  local id = vim.lsp.start_client({
    name = "cellc",
    cmd = { os.getenv("CELLC"), "lsp" },
    root_dir = vim.fn.fnamemodify(os.getenv("CELL_FILE"), ":h"),
  })
  say("started client " .. tostring(id))
  vim.lsp.buf_attach_client(buf, id)
  local got = vim.wait(20000, function() return #vim.diagnostic.get(buf) > 0 end, 50)
  if not got then say("no diagnostics") end
  for _, d in ipairs(vim.diagnostic.get(buf)) do
    local code = d.code or (d.user_data and d.user_data.lsp and d.user_data.lsp.code) or "?"
    local first = vim.split(d.message, "\n")[1]
    say(string.format("diagnostic %d:%d severity=%d %s %s", d.lnum + 1, d.col + 1, d.severity, code, first))
  end
  local client = vim.lsp.get_client_by_id(id)
  local function ask(method, line, col)
    local params = { textDocument = { uri = vim.uri_from_bufnr(buf) }, position = { line = line, character = col } }
    local r = client.request_sync(method, params, 10000, buf)
    if not r then return nil, "timeout" end
    if r.err then return nil, vim.inspect(r.err) end
    return r.result
  end
  local hl, hc = tonumber(os.getenv("HOVER_LINE")), tonumber(os.getenv("HOVER_COL"))
  local h, e = ask("textDocument/hover", hl, hc)
  if h then
    say(string.format("hover %d:%d", hl + 1, hc + 1))
    for _, l in ipairs(vim.split(h.contents.value, "\n")) do say("  | " .. l) end
  else
    say("hover failed: " .. tostring(e))
  end
  local dl, dc = tonumber(os.getenv("DEF_LINE")), tonumber(os.getenv("DEF_COL"))
  local d, e2 = ask("textDocument/definition", dl, dc)
  if d then
    local loc = d[1] or d
    say(string.format("definition %d:%d -> %s %d:%d", dl + 1, dc + 1,
      vim.fn.fnamemodify(vim.uri_to_fname(loc.uri), ":t"), loc.range.start.line + 1, loc.range.start.character + 1))
  else
    say("definition failed: " .. tostring(e2))
  end
  client.stop()
end)
if not ok then say("error: " .. tostring(err)) end
finish()
"#;

fn nvim() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("CELLC_NVIM") {
        return Some(PathBuf::from(p));
    }
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join("nvim"))
            .find(|p| p.is_file())
    })
}

#[test]
fn neovim_gets_diagnostics_hover_and_definition() {
    if std::env::var_os("CELLC_SKIP_NVIM").is_some_and(|v| v == "1") {
        eprintln!("CELLC_SKIP_NVIM=1: the Neovim test is skipped");
        return;
    }
    let nvim = nvim().expect(
        "no `nvim`: run ./scripts/test (it installs Debian's neovim), set CELLC_NVIM, or set CELLC_SKIP_NVIM=1 to skip",
    );
    let dir = std::env::temp_dir().join(format!("cellc-nvim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // The example, with a misspelt task in an `after` set.
    let example = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/small_glue.cell"
    ))
    .unwrap();
    let text = example.replace("after = {seam_a};", "after = {seam_aa};");
    assert_ne!(text, example);
    let file = dir.join("small_glue.cell");
    std::fs::write(&file, &text).unwrap();
    let script = dir.join("client.lua");
    std::fs::write(&script, SCRIPT).unwrap();
    let out = dir.join("transcript.txt");
    let find = |needle: &str, shift: usize| -> (usize, usize) {
        let (i, line) = text
            .lines()
            .enumerate()
            .find(|(_, l)| l.contains(needle))
            .unwrap();
        (i, line.find(needle).unwrap() + shift)
    };
    let (hl, hc) = find("robot G1", 6);
    let (dl, dc) = find("reach = {seam_a,", 9);
    let (tl, _) = find("task seam_a", 0);
    let (el, ec) = find("{seam_aa}", 1);
    let status = Command::new(&nvim)
        .args(["--headless", "--clean", "-n", "-c"])
        .arg(format!("luafile {}", script.display()))
        .env("CELLC", env!("CARGO_BIN_EXE_cellc"))
        .env("CELL_FILE", &file)
        .env("CELL_OUT", &out)
        .env("HOVER_LINE", hl.to_string())
        .env("HOVER_COL", hc.to_string())
        .env("DEF_LINE", dl.to_string())
        .env("DEF_COL", dc.to_string())
        .status()
        .expect("run nvim");
    let transcript = std::fs::read_to_string(&out)
        .unwrap_or_else(|e| panic!("nvim ({status}) wrote no transcript: {e}"));
    println!("{transcript}");
    assert!(status.success(), "nvim exited with {status}");
    let want_diag = format!(
        "diagnostic {}:{} severity=1 E0102 unknown task `seam_aa`",
        el + 1,
        ec + 1
    );
    assert!(
        transcript.contains(&want_diag),
        "no {want_diag:?} in\n{transcript}"
    );
    // The file has had an error since it was opened, so there is no checked model yet:
    // the hover shows the robot's declaration.
    assert!(transcript.contains("  | **robot** `G1`"), "{transcript}");
    assert!(
        transcript.contains("  |     reach = {seam_a, seam_b, seam_c};"),
        "{transcript}"
    );
    let want_def = format!(
        "definition {}:{} -> small_glue.cell {}:{}",
        dl + 1,
        dc + 1,
        tl + 1,
        8
    );
    assert!(
        transcript.contains(&want_def),
        "no {want_def:?} in\n{transcript}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
