#!/usr/bin/env python3
"""Check the Dockerfile for real without a container engine: `make docker-check`.

No engine can pull `python:3.11-slim` here, but Debian's packages are reachable, so:

1. **Base.** `debootstrap --variant=minbase bookworm` — the release and variant that
   `python:3.11-slim` is built on (debian:bookworm-slim) — plus the Python the image
   provides. The bridge, stated honestly: the official image has CPython 3.11 built from
   source in /usr/local with `python` and `pip` on PATH; here it is Debian bookworm's own
   python3 (3.11 too: the same cp311 ABI, so the same manylinux wheels) in a venv at
   /usr/local/python, first on PATH. What this proves is what the Dockerfile adds on top
   of a minimal bookworm: that `pip install .` finds wheels for every dependency, that
   those wheels find every shared library they need, that the server starts as the
   image's user and answers. What it does not prove is python.org's build of CPython.
   The base is cached outside the repository (FLYCORE_DOCKER_CACHE, default
   /var/cache/flycore-docker-check), keyed by its recipe; it is built once.
2. **Build.** A fresh overlay over the cached base; each Dockerfile instruction is
   carried out in it as `docker build` would (ENV, WORKDIR, COPY from this checkout,
   RUN under /bin/sh -c in a chroot, USER, EXPOSE, VOLUME, CMD). An instruction this
   script does not know stops the check: a Dockerfile change cannot pass unexamined.
3. **Run.** The CMD, verbatim, as the image's user, in a network namespace of its own
   (as `docker run` gives a container: it listens on 0.0.0.0 inside, on the image's own
   ports, reaching nothing outside) with FLYCORE_TOKEN set as `docker run -e` would; then
   `/health` and `/` are fetched with that token from inside the namespace.

Exit status 0: the image builds and serves; 1: it does not (the reason is printed);
77: the check cannot run on this machine (not root, or no debootstrap/chroot/unshare).
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RELEASE = "bookworm"  # python:3.11-slim's base: debian:bookworm-slim
MIRROR = os.environ.get("FLYCORE_DEBIAN_MIRROR", "http://deb.debian.org/debian")
# The slim image's own runtime packages (ca-certificates, netbase, tzdata) and the
# bridge's Python: Debian's python3 (3.11) and its venv module.
PACKAGES = ("ca-certificates", "netbase", "tzdata", "python3", "python3-venv")
BRIDGE_PYTHON = "/usr/local/python"  # the venv that stands in for /usr/local's CPython
PATH = f"{BRIDGE_PYTHON}/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin"
SKIP = 77


def say(msg: str) -> None:
    print(f"docker-check: {msg}", flush=True)


def cannot_run() -> str | None:
    """Why the check cannot run here, or None (installs debootstrap where it can)."""
    if os.geteuid() != 0:
        return "needs root (debootstrap, chroot, mount and unshare)"
    if shutil.which("debootstrap") is None and shutil.which("apt-get"):
        say("installing debootstrap (apt-get)")
        subprocess.run("apt-get install -y -q debootstrap >/dev/null 2>&1 || (apt-get update "
                       "-q >/dev/null && apt-get install -y -q debootstrap >/dev/null)",
                       shell=True, check=False)
    for tool in ("debootstrap", "chroot", "unshare", "mount", "ip"):
        if shutil.which(tool) is None:
            return f"{tool} is not installed"
    return None


def run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, check=True, **kw)


# --- 1. the base root -----------------------------------------------------------------

def base_root(cache: Path) -> Path:
    recipe = json.dumps({"release": RELEASE, "variant": "minbase", "packages": PACKAGES,
                         "bridge": BRIDGE_PYTHON})
    key = hashlib.sha256(recipe.encode()).hexdigest()[:12]
    base = cache / f"{RELEASE}-{key}"
    if (base / ".complete").exists():
        say(f"base root cached at {base}")
        return base
    cache.mkdir(parents=True, exist_ok=True)
    building = Path(tempfile.mkdtemp(prefix=f"{RELEASE}-", dir=cache))
    say(f"building the base root ({RELEASE}, minbase) in {building}: minutes, once")
    start = time.monotonic()
    run(["debootstrap", "--variant=minbase", f"--include={','.join(PACKAGES)}", RELEASE,
         str(building), MIRROR], stdout=subprocess.DEVNULL)
    run(["chroot", str(building), "/usr/bin/python3", "-m", "venv", BRIDGE_PYTHON])
    run(["chroot", str(building), "/bin/sh", "-c",
         f"ln -s python3 {BRIDGE_PYTHON}/bin/python 2>/dev/null || true; apt-get clean"])
    (building / ".complete").write_text(recipe + "\n")
    building.rename(base)
    say(f"base root built in {time.monotonic() - start:.0f} s")
    return base


# --- 2. the build ---------------------------------------------------------------------

def instructions(dockerfile: Path) -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) of a Dockerfile, continuation lines joined."""
    out, pending = [], ""
    for line in dockerfile.read_text().splitlines():
        if not pending and (not line.strip() or line.lstrip().startswith("#")):
            continue
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        text = (pending + line).strip()
        pending = ""
        word, _, rest = text.partition(" ")
        out.append((word.upper(), rest.strip()))
    return out


def parse_env(args: str) -> dict[str, str]:
    words = shlex.split(args)
    if len(words) >= 2 and "=" not in words[0]:  # the legacy `ENV KEY value` form
        return {words[0]: " ".join(words[1:])}
    return dict(w.split("=", 1) for w in words)


class Image:
    """The root being built and the state `docker build` carries between instructions."""

    def __init__(self, root: Path):
        self.root = root
        self.env = {"PATH": PATH, "HOME": "/root"}
        self.workdir = "/"
        self.user = "root"
        self.cmd: list[str] | None = None
        self.exposed: list[str] = []

    def path(self, inside: str) -> Path:
        return self.root / inside.lstrip("/")

    def chroot(self, argv: list[str], user: str | None = None, env: dict | None = None,
               **kw) -> list[str]:
        user = user or self.user
        # runc makes a missing working directory, as here the RUN after `rm -rf /src`
        self.path(self.workdir).mkdir(parents=True, exist_ok=True)
        return ["chroot", f"--userspec={user}:{user}" if user != "root" else "--userspec=0:0",
                str(self.root), "/usr/bin/env", "-i",
                *[f"{k}={v}" for k, v in {**self.env, **(env or {})}.items()],
                "/bin/sh", "-c", f"cd {shlex.quote(self.workdir)} && exec \"$@\"", "sh",
                *argv]

    def home_of(self, user: str) -> str:
        for line in self.path("/etc/passwd").read_text().splitlines():
            f = line.split(":")
            if f[0] == user or f[2] == user:
                return f[5]
        raise SystemExit(f"USER {user}: no such user in the image")

    def apply(self, op: str, args: str, context: Path) -> None:
        if op == "FROM":
            if args.split()[0] != "python:3.11-slim":
                raise SystemExit(f"FROM {args}: this check bridges python:3.11-slim only")
        elif op == "ENV":
            self.env.update(parse_env(args))
        elif op == "WORKDIR":
            self.workdir = os.path.join(self.workdir, args)
            self.path(self.workdir).mkdir(parents=True, exist_ok=True)
        elif op == "COPY":
            *sources, dest = shlex.split(args)
            if any(s.startswith("--") for s in sources):
                raise SystemExit(f"COPY {args}: flags are not supported by this check")
            target = os.path.join(self.workdir, dest)
            for s in sources:
                src = (context / s).resolve()
                if context not in src.parents and src != context:
                    raise SystemExit(f"COPY {s}: outside the build context")
                if src.is_dir():  # docker copies a directory's contents
                    shutil.copytree(src, self.path(target), dirs_exist_ok=True,
                                    ignore=shutil.ignore_patterns("__pycache__"))
                else:
                    into = self.path(target)
                    if dest.endswith("/"):
                        into.mkdir(parents=True, exist_ok=True)
                        into = into / src.name
                    shutil.copy2(src, into)
        elif op == "RUN":
            say(f"RUN {args}")
            start = time.monotonic()
            run(self.chroot(["/bin/sh", "-c", args]))
            say(f"  ({time.monotonic() - start:.0f} s)")
        elif op == "USER":
            self.user = args
            self.env["HOME"] = self.home_of(args)
        elif op == "EXPOSE":
            self.exposed += args.split()
        elif op == "VOLUME":
            for v in json.loads(args) if args.startswith("[") else args.split():
                self.path(v).mkdir(parents=True, exist_ok=True)
        elif op == "CMD":
            if not args.startswith("["):
                raise SystemExit("CMD: only the exec (JSON) form is supported by this check")
            self.cmd = json.loads(args)
        else:
            raise SystemExit(f"{op}: an instruction this check does not know; teach it "
                             f"(.ci/docker_check.py) before the Dockerfile uses it")


# --- 3. the run -----------------------------------------------------------------------

PROBE = r"""
import json, os, sys, time, urllib.request
port, token, timeout, pidfile = int(sys.argv[1]), sys.argv[2], float(sys.argv[3]), sys.argv[4]
def get(path):
    req = urllib.request.Request(f"http://127.0.0.1:{port}{path}",
                                 headers={"Authorization": f"Bearer {token}"})
    with urllib.request.urlopen(req, timeout=30) as r:
        return r.status, r.headers.get("content-type", ""), r.read()
def server_alive():
    try:
        pid = int(open(pidfile).read())
    except (OSError, ValueError):
        return True  # not started yet
    return os.path.exists(f"/proc/{pid}")
end = time.time() + timeout
while True:
    try:
        status, kind, body = get("/health")
        break
    except OSError as err:
        if not server_alive():
            sys.exit(f"the server exited before answering /health ({err})")
        if time.time() > end:
            sys.exit(f"no answer on /health in {timeout:.0f} s: {err}")
        time.sleep(1)
health = json.loads(body)
page = get("/")
print(json.dumps({"health": [status, health], "front": [page[0], page[1], len(page[2]),
                  page[2][:2000].decode("utf-8", "replace")]}))
"""


def serve_and_probe(image: Image, timeout: float) -> dict:
    token = secrets.token_urlsafe(16)
    port = next((p.split("/")[0] for p in image.exposed), "8000")
    pidfile = image.path("/tmp/.docker-check.pid")
    # A network namespace of its own, loopback up, the CMD in the background; the probe
    # runs in the same namespace with the host's Python (not the image's: the image is
    # what is under test).
    serve = shlex.join(image.chroot(image.cmd, env={"FLYCORE_TOKEN": token}))
    inner = (f"ip link set lo up && ({serve}"
             f" > {shlex.quote(str(image.path('/tmp/serve.log')))} 2>&1 & echo $! > "
             f"{shlex.quote(str(pidfile))}; wait) & "
             f"{shlex.quote(sys.executable)} -c {shlex.quote(PROBE)} {port} {token} {timeout} "
             f"{shlex.quote(str(pidfile))};"
             f" rc=$?; kill -TERM $(cat {shlex.quote(str(pidfile))}); wait; exit $rc")
    proc = subprocess.run(["unshare", "--net", "--fork", "/bin/sh", "-c", inner],
                          capture_output=True, text=True, timeout=timeout + 120)
    log = image.path("/tmp/serve.log")
    served = log.read_text() if log.exists() else ""
    if proc.returncode != 0:
        raise SystemExit(f"the image's CMD did not serve: {proc.stderr.strip()}\n"
                         f"--- flycore serve said:\n{served}")
    say("flycore serve said: " + " | ".join(served.strip().splitlines()[:6]))
    return json.loads(proc.stdout.strip().splitlines()[-1])


def check(result: dict) -> list[str]:
    """What is wrong with the probe's answers (empty: nothing)."""
    problems = []
    status, health = result["health"]
    if status != 200 or health.get("status") != "ok":
        problems.append(f"/health answered {status} {health}")
    if health.get("session") not in (None, "alive"):
        problems.append(f"/health: the session is {health.get('session')}")
    status, kind, size, text = result["front"]
    if status != 200 or "text/html" not in kind or "flycore" not in text.lower():
        problems.append(f"/ answered {status} {kind}, {size} bytes: not the front page")
    return problems


def main() -> int:
    why = cannot_run()
    if why:
        say(f"cannot run here: {why}")
        return SKIP
    cache = Path(os.environ.get("FLYCORE_DOCKER_CACHE", "/var/cache/flycore-docker-check"))
    base = base_root(cache)
    start = time.monotonic()
    work = Path(tempfile.mkdtemp(prefix="flycore-docker-check-"))
    merged = work / "root"
    for d in ("upper", "work", "root"):
        (work / d).mkdir()
    mounts: list[Path] = []
    try:
        run(["mount", "-t", "overlay", "overlay", "-o",
             f"lowerdir={base},upperdir={work / 'upper'},workdir={work / 'work'}",
             str(merged)])
        mounts.append(merged)
        for src, dst, kind in (("proc", "proc", "proc"), ("/dev", "dev", "rbind"),
                               ("tmpfs", "dev/shm", "tmpfs")):
            target = merged / dst
            if kind == "rbind":
                run(["mount", "--rbind", src, str(target)])
                run(["mount", "--make-rslave", str(target)])
            else:
                run(["mount", "-t", kind, src, str(target)])
            mounts.append(target)
        # As `docker build` does: the host's resolver; and where this machine reaches
        # PyPI through a TLS-inspecting proxy, its CA bundle (PIP_CERT), as a user
        # behind one passes theirs.
        shutil.copy2("/etc/resolv.conf", merged / "etc" / "resolv.conf")
        image = Image(merged)
        cert = os.environ.get("PIP_CERT")
        if cert and Path(cert).is_file():
            shutil.copy2(cert, merged / "etc" / "ssl" / "host-ca.crt")
            image.env["PIP_CERT"] = "/etc/ssl/host-ca.crt"
        for op, args in instructions(ROOT / "Dockerfile"):
            image.apply(op, args, ROOT)
        image.env.pop("PIP_CERT", None)
        built = time.monotonic() - start
        if image.cmd is None:
            raise SystemExit("the Dockerfile has no CMD")
        say(f"built in {built:.0f} s; CMD {shlex.join(image.cmd)} as {image.user}")
        result = serve_and_probe(image, timeout=300)
        problems = check(result)
        say(f"/health → {result['health']}; / → {result['front'][:3]}")
        for p in problems:
            say(f"FAIL: {p}")
        say(f"{'FAILED' if problems else 'OK'} in {time.monotonic() - start:.0f} s "
            f"(build {built:.0f} s)")
        return 1 if problems else 0
    except subprocess.CalledProcessError as err:
        say(f"FAIL: {shlex.join(err.cmd)} exited {err.returncode}")
        return 1
    finally:
        for m in reversed(mounts):
            subprocess.run(["umount", "-R", "-l", str(m)], check=False)
        still = [line.split()[1] for line in Path("/proc/mounts").read_text().splitlines()
                 if line.split()[1].startswith(str(work))]
        if still:  # never delete through a mount (/dev is bound in)
            say(f"left {work} in place: still mounted {still}")
        else:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
