"""A client of ``cellc serve``'s cell protocol (JSON Lines over TCP, optionally TLS).

It speaks the protocol of docs/PROTOCOL.md and nothing more, with the standard library
only, so that a plant's own tools (a dashboard, a test rig, a supervisor) can watch a
running cell or act as its operator:

>>> from cellc.client import connect
>>> with connect("127.0.0.1:7811", role="observer") as c:
...     print(c.welcome["robots"])
...     for msg in c.messages():
...         if msg["type"] == "cycle":
...             print(msg["cycle"], msg["time_s"])

With ``cellc serve --auth``, give the token (or ``token_file``, whose first line is the
token); with ``--tls-cert``, give ``tls=True`` (the system's roots) or ``tls_ca`` (a PEM
file of the certificates to trust). From a shell::

    python -m cellc.client HOST:PORT [--role operator] [--token-file F] [--tls-ca PEM]
                           [--watch | --state | --pause | --resume | --stop]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import ssl
import sys
from typing import Any, Dict, Iterator, List, Optional, Union

__all__ = ["Client", "ClientError", "connect", "main"]

PROTOCOL = 1
#: The longest line the executor sends or accepts (1 MiB), and so the client too.
MAX_LINE = 1 << 20

PathLike = Union[str, "os.PathLike[str]"]


class ClientError(Exception):
    """The connection could not be made, was refused, or the executor answered an error.

    ``reply`` is the executor's ``error`` message when there was one.
    """

    def __init__(self, message: str, reply: Optional[Dict[str, Any]] = None):
        super().__init__(message)
        self.reply = reply


def _address(address: str) -> tuple:
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        raise ClientError(f"`{address}` is not HOST:PORT")
    return host.strip("[]"), int(port)


def _read_token(path: PathLike) -> str:
    try:
        with open(path, encoding="utf-8") as f:
            token = f.readline().strip()
    except OSError as e:
        raise ClientError(f"cannot read the token file `{os.fspath(path)}`: {e.strerror}") from None
    if not token:
        raise ClientError(f"the token file `{os.fspath(path)}` has no token on its first line")
    return token


class Client:
    """One connection to ``cellc serve``, welcomed in ``role``.

    ``welcome`` is the executor's ``welcome``. Lines the executor sent before the
    ``ack`` of the hello (commands, to a cell) are the first of :meth:`messages`.
    """

    def __init__(
        self,
        address: str,
        *,
        role: str = "observer",
        cell: Optional[str] = None,
        token: Optional[str] = None,
        token_file: Optional[PathLike] = None,
        tls: bool = False,
        tls_ca: Optional[PathLike] = None,
        server_name: Optional[str] = None,
        timeout: float = 10.0,
    ):
        if role not in ("cell", "operator", "observer"):
            raise ClientError(f"`{role}` is not a role (cell, operator or observer)")
        if token is not None and token_file is not None:
            raise ClientError("give the token or the token file, not both")
        if token_file is not None:
            token = _read_token(token_file)
        host, port = _address(address)
        try:
            raw = socket.create_connection((host, port), timeout=timeout)
        except OSError as e:
            raise ClientError(f"cannot connect to {address}: {e.strerror or e}") from None
        sock: socket.socket = raw
        if tls or tls_ca is not None:
            try:
                ctx = ssl.create_default_context(cafile=os.fspath(tls_ca) if tls_ca is not None else None)
            except (OSError, ssl.SSLError) as e:
                raw.close()
                raise ClientError(f"cannot read the CA file `{os.fspath(tls_ca)}`: {e}") from None
            try:
                sock = ctx.wrap_socket(raw, server_hostname=server_name or host)
            except ssl.SSLCertVerificationError as e:
                raw.close()
                raise ClientError(f"TLS: the executor's certificate is not trusted: {e.verify_message}") from None
            except (ssl.SSLError, OSError) as e:
                raw.close()
                raise ClientError(f"TLS with {address} failed: {e}") from None
        self._sock = sock
        # Lines are cut from this buffer by hand (not a socket file): a read that times
        # out keeps what came so far, and the connection stays usable.
        self._buf = bytearray()
        self._pending: List[Dict[str, Any]] = []
        self.address = address
        self.role = role
        hello: Dict[str, Any] = {"type": "hello", "protocol": PROTOCOL, "role": role}
        if cell is not None:
            hello["cell"] = cell
        if token is not None:
            hello["token"] = token
        self.send(hello)
        welcome: Optional[Dict[str, Any]] = None
        while True:
            try:
                msg = self.recv(timeout)
            except TimeoutError:
                self.close()
                raise ClientError(f"{address} sent no welcome within {timeout} s") from None
            if msg is None:
                self.close()
                raise ClientError(f"{address} closed the connection before its welcome")
            kind = msg.get("type")
            if kind == "error":
                self.close()
                raise ClientError(msg.get("message", "refused"), msg)
            if kind == "welcome" and welcome is None:
                welcome = msg
            elif kind == "ack" and msg.get("of") == "hello":
                break
            else:
                self._pending.append(msg)
        self.welcome: Dict[str, Any] = welcome or {}

    # -- lines ---------------------------------------------------------------------

    def send(self, msg: Dict[str, Any]) -> None:
        """Send one message (a dict with a ``type``)."""
        line = json.dumps(msg, separators=(",", ":")) + "\n"
        try:
            self._sock.sendall(line.encode("utf-8"))
        except OSError as e:
            raise ClientError(f"sending to {self.address} failed: {e}") from None

    def recv(self, timeout: Optional[float] = None) -> Optional[Dict[str, Any]]:
        """The next message, ``None`` once the executor closed the connection.

        Raises ``TimeoutError`` when ``timeout`` seconds pass without one.
        """
        if self._pending:
            return self._pending.pop(0)
        line = self._line(timeout)
        if line is None:
            return None
        if len(line) > MAX_LINE:
            raise ClientError(f"{self.address} sent a line longer than {MAX_LINE} bytes")
        try:
            msg = json.loads(line)
        except ValueError:
            raise ClientError(f"{self.address} sent a line that is not JSON: {line[:200]!r}") from None
        if not isinstance(msg, dict):
            raise ClientError(f"{self.address} sent a line that is not an object: {line[:200]!r}")
        return msg

    def _line(self, timeout: Optional[float]) -> Optional[bytes]:
        while True:
            nl = self._buf.find(b"\n")
            if nl >= 0:
                line = bytes(self._buf[: nl + 1])
                del self._buf[: nl + 1]
                return line
            if len(self._buf) > MAX_LINE:
                return bytes(self._buf)
            self._sock.settimeout(timeout)
            try:
                chunk = self._sock.recv(1 << 16)
            except socket.timeout:
                raise TimeoutError(f"no message from {self.address} within {timeout} s") from None
            except OSError as e:
                raise ClientError(f"reading from {self.address} failed: {e}") from None
            finally:
                self._sock.settimeout(None)
            if not chunk:
                if self._buf:
                    line = bytes(self._buf)
                    self._buf.clear()
                    return line
                return None
            self._buf += chunk

    def messages(self, timeout: Optional[float] = None) -> Iterator[Dict[str, Any]]:
        """Every message from now on, until the executor closes the connection."""
        while True:
            msg = self.recv(timeout)
            if msg is None:
                return
            yield msg

    def request(self, msg: Dict[str, Any], timeout: float = 10.0) -> Dict[str, Any]:
        """Send ``msg`` and return its answer: its ``ack`` (or the reply named after the
        query); an ``error`` raises :class:`ClientError`. Other messages that arrive
        meanwhile are kept for :meth:`messages`."""
        kind = msg.get("type")
        want = msg.get("what") if kind == "query" else None
        self.send(msg)
        held: List[Dict[str, Any]] = []
        try:
            while True:
                m = self.recv(timeout)
                if m is None:
                    raise ClientError(f"{self.address} closed the connection before answering `{kind}`")
                t = m.get("type")
                if t == "error":
                    raise ClientError(m.get("message", "refused"), m)
                if (want is not None and t == want) or (t == "ack" and m.get("of") == kind):
                    return m
                held.append(m)
        finally:
            self._pending.extend(held)

    # -- what the roles may do -----------------------------------------------------

    def state(self) -> Dict[str, Any]:
        """The executor's state (``query state``): cycle, time, run, robots, done."""
        return self.request({"type": "query", "what": "state"})

    def pause(self) -> Dict[str, Any]:
        """Operators: no new command; motions under way finish."""
        return self.request({"type": "pause"})

    def resume(self) -> Dict[str, Any]:
        """Operators: decide again, after a pause or a stop."""
        return self.request({"type": "resume"})

    def stop(self) -> Dict[str, Any]:
        """Operators: finish the cycle under way, then send nothing more."""
        return self.request({"type": "stop", "at": "cycle_end"})

    def reload(self) -> Dict[str, Any]:
        """Operators: read the cell file again (docs/PROTOCOL.md says what may change)."""
        return self.request({"type": "reload"})

    # -- closing -------------------------------------------------------------------

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def connect(address: str, **kwargs: Any) -> Client:
    """A :class:`Client` connected and welcomed (see its arguments)."""
    return Client(address, **kwargs)


def main(argv: Optional[List[str]] = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m cellc.client",
        description="Watch or operate a cell that `cellc serve` runs.",
    )
    p.add_argument("address", metavar="HOST:PORT", help="cellc serve's --listen address")
    p.add_argument("--role", default=None, choices=["operator", "observer"],
                   help="the role to ask for (default: observer; operator for --pause/--resume/--stop)")
    p.add_argument("--token-file", metavar="FILE", help="the token, on the file's first line (serve --auth)")
    p.add_argument("--tls", action="store_true", help="speak TLS, trusting the system's roots")
    p.add_argument("--tls-ca", metavar="PEM", help="speak TLS, trusting the certificates of this file")
    p.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for an answer (default 10)")
    what = p.add_mutually_exclusive_group()
    what.add_argument("--watch", action="store_true", help="print every message as a JSON line (the default)")
    what.add_argument("--state", action="store_true", help="print the executor's state and end")
    what.add_argument("--pause", action="store_true", help="pause the cell (operator)")
    what.add_argument("--resume", action="store_true", help="resume the cell (operator)")
    what.add_argument("--stop", action="store_true", help="stop the cell at the end of its cycle (operator)")
    a = p.parse_args(argv)
    acts = a.pause or a.resume or a.stop
    role = a.role or ("operator" if acts else "observer")
    try:
        with connect(a.address, role=role, token_file=a.token_file, tls=a.tls, tls_ca=a.tls_ca,
                     timeout=a.timeout) as c:
            if a.state:
                print(json.dumps(c.state()))
            elif acts:
                print(json.dumps(c.pause() if a.pause else c.resume() if a.resume else c.stop()))
            else:
                print(json.dumps(c.welcome), flush=True)
                for msg in c.messages():
                    print(json.dumps(msg), flush=True)
    except ClientError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except TimeoutError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
