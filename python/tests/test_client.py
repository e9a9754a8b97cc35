"""cellc.client against a real `cellc serve` and `cellc twin`: plain TCP, then TLS with
tokens (an operator pauses and resumes the cell; the wrong CA, a wrong token and an
observer's pause are refused with clear errors), and the command line."""

import json
import pathlib
import shutil
import subprocess
import sys
import threading

import pytest

from cellc.client import ClientError, connect

from conftest import ROOT

UNDERBODY = ROOT / "examples" / "underbody.cell"


class Serve:
    """`cellc serve` on an ephemeral port, its log drained on a thread."""

    def __init__(self, cellc_bin, *args):
        self.proc = subprocess.Popen(
            [str(cellc_bin), "serve", str(UNDERBODY), "--listen", "127.0.0.1:0", *args],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.log = []
        for line in self.proc.stderr:
            self.log.append(line)
            if line.startswith("serve: listening on "):
                self.addr = line.split()[3]
                break
        else:
            raise AssertionError("cellc serve ended before listening:\n" + "".join(self.log))
        threading.Thread(target=lambda: self.log.extend(self.proc.stderr), daemon=True).start()

    def close(self):
        self.proc.kill()
        self.proc.wait()


@pytest.fixture
def serve(cellc_bin):
    started = []

    def start(*args):
        s = Serve(cellc_bin, *args)
        started.append(s)
        return s

    yield start
    for s in started:
        s.close()


def twin(cellc_bin, addr, *args):
    return subprocess.Popen(
        [str(cellc_bin), "twin", str(UNDERBODY), "--connect", addr, "--speed", "40", *args],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_an_observer_follows_the_cycles(cellc_bin, serve):
    s = serve()
    with connect(s.addr, role="observer", timeout=10) as c:
        assert c.welcome["type"] == "welcome"
        assert c.welcome["robots"] == ["R00", "R01", "R02", "R03"]
        t = twin(cellc_bin, s.addr, "--cycles", "3")
        cycles, commands = [], 0
        for msg in c.messages(timeout=60):
            if msg["type"] == "command":
                commands += 1
            if msg["type"] == "cycle":
                cycles.append(msg)
                if len(cycles) == 3:
                    break
        assert t.wait(60) == 0, t.stderr.read()
        assert [m["cycle"] for m in cycles] == [1, 2, 3]
        assert all(m["time_s"] > 0 for m in cycles)
        assert commands >= 3 * 12
        state = c.state()
        assert state["cycle"] == 3 and state["run"] == "running"
        # An observer may not act: the executor's refusal is the error.
        with pytest.raises(ClientError, match="observer.*may not send `pause`"):
            c.pause()


def openssl_certificates(d: pathlib.Path):
    """A CA and a certificate for 127.0.0.1 signed by it, and another CA."""
    openssl = shutil.which("openssl")
    assert openssl, "openssl is needed to make the test's certificates (scripts/test installs it)"

    def run(*args):
        subprocess.run([openssl, *args], check=True, capture_output=True, cwd=d)

    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    for ca in ("ca", "other-ca"):
        run("req", "-x509", *ec, "-keyout", f"{ca}.key", "-out", f"{ca}.pem", "-days", "2",
            "-subj", f"/CN=cellc test {ca}",
            "-addext", "basicConstraints=critical,CA:TRUE",
            "-addext", "keyUsage=critical,keyCertSign,cRLSign")
    run("req", *ec, "-keyout", "key.pem", "-out", "leaf.csr", "-subj", "/CN=127.0.0.1")
    (d / "leaf.ext").write_text(
        "subjectAltName=IP:127.0.0.1,DNS:localhost\n"
        "basicConstraints=CA:FALSE\n"
        "keyUsage=critical,digitalSignature\n"
        "extendedKeyUsage=serverAuth\n"
    )
    run("x509", "-req", "-in", "leaf.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
        "-CAcreateserial", "-out", "cert.pem", "-days", "2", "-extfile", "leaf.ext")
    return d / "ca.pem", d / "cert.pem", d / "key.pem", d / "other-ca.pem"


def tokens(cellc_bin, d: pathlib.Path):
    """Tokens of every role in files, and the --auth file of their digests."""
    entries = []
    files = {}
    for role in ("cell", "operator", "observer"):
        out = subprocess.run([str(cellc_bin), "serve", "--new-token", role],
                             capture_output=True, text=True, check=True)
        entries.append(out.stdout)
        files[role] = d / f"{role}.token"
        files[role].write_text(out.stderr.splitlines()[0] + "\n")
    auth = d / "auth.toml"
    auth.write_text("".join(entries))
    return auth, files


def test_tls_and_tokens_an_operator_pauses_and_resumes(cellc_bin, serve, tmp_path):
    ca, cert, key, other = openssl_certificates(tmp_path)
    auth, tok = tokens(cellc_bin, tmp_path)
    s = serve("--auth", str(auth), "--tls-cert", str(cert), "--tls-key", str(key))
    # Without the CA, or with another one, the certificate is not trusted.
    with pytest.raises(ClientError, match="not trusted"):
        connect(s.addr, tls_ca=other, token_file=tok["observer"])
    # A wrong token, and none, are refused by the executor.
    bad = tmp_path / "bad.token"
    bad.write_text("0" * 64 + "\n")
    with pytest.raises(ClientError, match="hello refused"):
        connect(s.addr, tls_ca=ca, token_file=bad)
    with pytest.raises(ClientError, match="hello refused"):
        connect(s.addr, tls_ca=ca)
    with pytest.raises(ClientError, match="cannot read the token file"):
        connect(s.addr, tls_ca=ca, token_file=tmp_path / "missing.token")

    t = twin(cellc_bin, s.addr, "--cycles", "1000", "--tls-ca", str(ca), "--token-file", str(tok["cell"]))
    try:
        with connect(s.addr, role="operator", tls_ca=ca, token_file=tok["operator"]) as op:
            # Wait for the first cycle, then pause.
            for msg in op.messages(timeout=60):
                if msg["type"] == "cycle":
                    break
            assert op.pause()["of"] == "pause"
            assert op.state()["run"] == "paused"
            # The command line, as an observer over TLS: the same state.
            out = subprocess.run(
                [sys.executable, "-m", "cellc.client", s.addr, "--state", "--tls-ca", str(ca),
                 "--token-file", str(tok["observer"])],
                capture_output=True, text=True, timeout=60, cwd=ROOT / "python",
            )
            assert out.returncode == 0, out.stderr
            assert json.loads(out.stdout)["run"] == "paused"
            # The command line refuses an observer's pause with the executor's reason.
            out = subprocess.run(
                [sys.executable, "-m", "cellc.client", s.addr, "--pause", "--role", "observer",
                 "--tls-ca", str(ca), "--token-file", str(tok["observer"])],
                capture_output=True, text=True, timeout=60, cwd=ROOT / "python",
            )
            assert out.returncode == 1
            assert "error:" in out.stderr and "pause" in out.stderr, out.stderr
            assert op.resume()["of"] == "resume"
            # The cell runs again: one more cycle completes.
            before = op.state()["cycle"]
            for msg in op.messages(timeout=60):
                if msg["type"] == "cycle" and msg["cycle"] > before:
                    break
            assert op.state()["run"] == "running"
    finally:
        t.kill()
        t.wait()
    journal_refusals = [l for l in s.log if "refused" in l]
    assert journal_refusals, "".join(s.log)
    # Tokens are never logged.
    text = "".join(s.log)
    for f in tok.values():
        assert f.read_text().strip() not in text
