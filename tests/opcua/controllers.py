"""Robot controllers behind an OPC UA server (Python asyncua), for the tests of
`cellc bridge opcua` (tests/opcua.rs). Written against docs/BRIDGES.md, not against
the bridge: each robot is an object with a method Start(id: Int64, target: String) and
String variables Phase and At. Its namespace URI and NodeIds are its own (not the
twin's), and one robot's Phase has the browse name `State`, so that a map must give its
NodeId.

A robot plays its motions with short random times: a move, then work at a task (or,
now and then, work quicker than a notification: Moving -> Idle at once), an
interruption with probability --interrupt on arrival at a task (Broken), a recover
move home (Repairing, then Idle). A repeated command id is a no-op; an unknown target
is refused with BadInvalidArgument, a robot that is busy with BadInvalidState, and
with probability --reject a fresh command with BadResourceUnavailable.

The robots' state is saved to --state after every change and read back at start with
the time of every pending step, so that the test can kill this server and start it
again: the robots go on as if only their OPC UA server had been away (steps that fell
due meanwhile happen at start, with their own timestamps).

SIGUSR1 writes a Phase value no robot has (`Dancing`) on the first robot and puts the
true one back right after: a malformed report for the bridge to log and count.

It prints `listening` once the server is up. Exit with SIGTERM.
"""

import argparse
import asyncio
import json
import os
import random
import signal
from datetime import datetime, timezone
from pathlib import Path

from asyncua import Server, ua
from asyncua.common.methods import uamethod
from asyncua.crypto.permission_rules import User, UserRole

NS = "urn:cellc-tests:plc:robots"


def stamp(t):
    return datetime.fromtimestamp(t, timezone.utc)


class Robot:
    def __init__(self, name):
        self.name = name
        self.phase = "Idle"
        self.at = "home"
        self.last_id = None
        self.recover = False
        self.target = None
        self.due = None  # (wall time, step)
        self.changed = 0.0
        self.nodes = None  # (phase node, at node)

    def dump(self):
        return {
            "phase": self.phase,
            "at": self.at,
            "last_id": self.last_id,
            "recover": self.recover,
            "target": self.target,
            "due": self.due,
            "changed": self.changed,
        }

    def load(self, d):
        self.phase = d["phase"]
        self.at = d["at"]
        self.last_id = d["last_id"]
        self.recover = d["recover"]
        self.target = d["target"]
        self.due = tuple(d["due"]) if d["due"] else None
        self.changed = d["changed"]


class Cell:
    def __init__(self, args, server):
        self.args = args
        self.server = server
        self.rng = random.Random(args.seed)
        self.robots = {r: Robot(r) for r in args.robots.split(",")}
        self.tasks = set(args.tasks.split(","))
        self.state = Path(args.state)
        if self.state.exists():
            saved = json.loads(self.state.read_text())
            for name, d in saved.items():
                self.robots[name].load(d)
        self.calls = 0

    def save(self):
        tmp = self.state.with_suffix(".tmp")
        tmp.write_text(json.dumps({n: r.dump() for n, r in self.robots.items()}))
        os.replace(tmp, self.state)

    def duration(self, lo, hi):
        return self.rng.uniform(lo, hi)

    async def write(self, node, value, t):
        dv = ua.DataValue(
            ua.Variant(value, ua.VariantType.String),
            SourceTimestamp=stamp(t),
            ServerTimestamp=stamp(t),
        )
        await self.server.write_attribute_value(node.nodeid, dv)

    async def show(self, r, t, at_too):
        phase_node, at_node = r.nodes
        if at_too:
            await self.write(at_node, r.at, t)
        await self.write(phase_node, r.phase, t)
        r.changed = t

    async def start(self, name, cid, target):
        r = self.robots[name]
        self.calls += 1
        print(f"start {name} {cid} {target}", flush=True)
        if r.last_id == cid:
            return None
        if target != "home" and target not in self.tasks:
            return ua.StatusCodes.BadInvalidArgument
        if r.phase not in ("Idle", "Broken"):
            return ua.StatusCodes.BadInvalidState
        if self.rng.random() < self.args.reject:
            return ua.StatusCodes.BadResourceUnavailable
        now = datetime.now(timezone.utc).timestamp()
        r.last_id = cid
        r.recover = r.phase == "Broken"
        r.phase = "Moving"
        r.target = target
        r.due = (now + self.duration(0.02, 0.06), "arrive")
        self.save()
        await self.show(r, now, False)
        return None

    async def step(self, r):
        t, what = r.due
        r.due = None
        at_too = False
        if what == "arrive":
            r.at = r.target
            at_too = True
            if r.target == "home":
                if r.recover:
                    r.phase = "Repairing"
                    r.due = (t + self.duration(0.05, 0.1), "repaired")
                else:
                    r.phase = "Idle"
            elif self.rng.random() < self.args.interrupt:
                r.phase = "Broken"
            elif self.rng.random() < self.args.quick:
                r.phase = "Idle"
            else:
                r.phase = "Working"
                r.due = (t + self.duration(0.02, 0.06), "done")
        elif what == "done":
            r.phase = "Idle"
        elif what == "repaired":
            r.phase = "Idle"
            r.recover = False
        self.save()
        await self.show(r, t, at_too)

    async def run(self):
        while True:
            now = datetime.now(timezone.utc).timestamp()
            due = sorted(
                (r for r in self.robots.values() if r.due and r.due[0] <= now),
                key=lambda r: r.due[0],
            )
            for r in due:
                await self.step(r)
            await asyncio.sleep(0.003)


class Passwords:
    def __init__(self, user, password):
        self.user = user
        self.password = password

    def get_user(self, iserver, username=None, password=None, certificate=None):
        if username == self.user and password == self.password:
            return User(role=UserRole.User)
        return None


async def main():
    p = argparse.ArgumentParser()
    p.add_argument("--port", type=int, required=True)
    p.add_argument("--robots", required=True)
    p.add_argument("--tasks", required=True)
    p.add_argument("--state", required=True)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--interrupt", type=float, default=0.04)
    p.add_argument("--reject", type=float, default=0.0)
    p.add_argument("--quick", type=float, default=0.1)
    p.add_argument("--state-name", default="", help="the robot whose Phase is called State")
    p.add_argument("--secure", help="DIR: SignAndEncrypt only; DIR/trusted holds the client certificates")
    p.add_argument("--user", help="NAME:PASSWORD, the only identity accepted")
    args = p.parse_args()

    user_manager = None
    if args.user:
        name, password = args.user.split(":", 1)
        user_manager = Passwords(name, password)
    server = Server(user_manager=user_manager) if user_manager else Server()
    await server.init()
    server.set_endpoint(f"opc.tcp://127.0.0.1:{args.port}/plc/")
    server.set_server_name("cellc tests PLC")
    if args.secure:
        from asyncua.crypto.cert_gen import setup_self_signed_certificate
        from asyncua.crypto.truststore import TrustStore
        from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions
        from cryptography.x509.oid import ExtendedKeyUsageOID

        d = Path(args.secure)
        uri = "urn:cellc-tests:plc"
        await server.set_application_uri(uri)
        await setup_self_signed_certificate(
            d / "server-key.pem",
            d / "server-cert.der",
            uri,
            "127.0.0.1",
            [ExtendedKeyUsageOID.SERVER_AUTH],
            {"commonName": "cellc tests PLC"},
        )
        await server.load_certificate(str(d / "server-cert.der"))
        await server.load_private_key(str(d / "server-key.pem"))
        server.set_security_policy([ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt])
        store = TrustStore([d / "trusted"], [])
        await store.load()
        validator = CertificateValidator(
            CertificateValidatorOptions.TRUSTED_VALIDATION | CertificateValidatorOptions.PEER_CLIENT,
            store,
        )
        server.set_certificate_validator(validator)
    else:
        server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
    if args.user:
        server.set_identity_tokens([ua.UserNameIdentityToken])
    idx = await server.register_namespace(NS)
    cell = Cell(args, server)
    plc = await server.nodes.objects.add_folder(ua.NodeId("PLC", idx), "PLC")
    for i, (name, r) in enumerate(cell.robots.items()):
        obj = await plc.add_object(ua.NodeId(f"PLC/Robots/{name}", idx), name)
        phase_name = "State" if name == args.state_name else "Phase"
        phase = await obj.add_variable(
            ua.NodeId(7000 + 10 * i, idx), phase_name, r.phase, ua.VariantType.String
        )
        at = await obj.add_variable(ua.NodeId(7001 + 10 * i, idx), "At", r.at, ua.VariantType.String)
        r.nodes = (phase, at)

        def handler(name):
            @uamethod
            async def start(parent, cid, target):
                code = await cell.start(name, cid, target)
                if code is not None:
                    raise ua.UaStatusCodeError(code)

            return start

        await obj.add_method(
            ua.NodeId(7002 + 10 * i, idx),
            "Start",
            handler(name),
            [ua.VariantType.Int64, ua.VariantType.String],
            [],
        )
    async with server:
        for r in cell.robots.values():
            await cell.show(r, r.changed or datetime.now(timezone.utc).timestamp(), True)
        loop = asyncio.get_running_loop()
        stop = asyncio.Event()
        loop.add_signal_handler(signal.SIGTERM, stop.set)

        def glitch():
            first = next(iter(cell.robots.values()))

            async def go():
                now = datetime.now(timezone.utc).timestamp()
                await cell.write(first.nodes[0], "Dancing", now)
                await asyncio.sleep(0.05)
                await cell.write(first.nodes[0], first.phase, now + 0.05)

            loop.create_task(go())

        loop.add_signal_handler(signal.SIGUSR1, glitch)
        print("listening", flush=True)
        runner = loop.create_task(cell.run())
        await stop.wait()
        runner.cancel()
        cell.save()


if __name__ == "__main__":
    asyncio.run(main())
