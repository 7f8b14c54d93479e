"""The far end of `safex.envs.external`: one env, served over stdin/stdout, in any Python.

This file runs as a standalone script under the *env's* interpreter (for the original Safety
Gym: Python 3.8, numpy 1.23, gym 0.15). It therefore imports nothing from safex and nothing
beyond the standard library and numpy, and stays valid Python 3.8 (annotations are strings
through ``from __future__``). The parent imports the same file for the frame codec, so the
two ends of the protocol cannot drift apart.

Protocol: every message is one frame ::

    <u32 header length> <u32 body length> <JSON header, UTF-8> <body>

The header's ``"arrays"`` lists ``[dtype, shape]`` for each array, whose raw little-endian
bytes are concatenated in the body. Only numeric and bool dtypes cross: no pickles, because
numpy 1.x and 2.x pickles are not interchangeable (and unpickling runs code).

The parent sends ``make`` once, then ``reset`` / ``step`` / ``attr`` / ``close``; every request
gets one reply with ``"ok": true`` or ``"ok": false`` and the child's traceback.
"""

from __future__ import annotations

import importlib
import json
import os
import struct
import sys
import threading
import traceback
from typing import Any


def _drop_script_dir() -> None:
    """Take this file's directory off sys.path before anything else is imported.

    Running a script puts its directory first on sys.path; ours holds safex's own modules
    (engine.py, world.py, ...), which must never shadow numpy's or the env's imports.
    """
    here = os.path.dirname(os.path.abspath(__file__))
    if sys.path and os.path.abspath(sys.path[0] or ".") == here:
        del sys.path[0]


if __name__ == "__main__":
    _drop_script_dir()

import numpy as np  # noqa: E402  (after _drop_script_dir on purpose)

PROTOCOL_VERSION = 1
PREFIX = struct.Struct("<II")
_ARRAY_KINDS = "biuf"  # bool, signed, unsigned, float: the only dtypes that cross
_INFO_ARRAY_LIMIT = 4096  # larger info arrays are dropped rather than slowing every step


# --------------------------------------------------------------------------- frame codec
def _little_endian(a: np.ndarray) -> np.ndarray:
    """A C-contiguous, little-endian copy (or view) of a numeric array."""
    if not a.flags.c_contiguous:  # (np.ascontiguousarray would turn a 0-d array into 1-d)
        a = a.copy(order="C")
    if a.dtype.kind not in _ARRAY_KINDS:
        raise TypeError(f"only bool/int/float arrays cross the pipe, got dtype {a.dtype}")
    if a.dtype.byteorder == ">":
        a = a.astype(a.dtype.newbyteorder("<"))
    return a


def pack_frame(header: dict[str, Any], arrays: tuple[np.ndarray, ...] | list[np.ndarray] = ()
               ) -> bytes:
    """One message as bytes: the header gains the arrays' dtypes and shapes."""
    parts = [_little_endian(np.asarray(a)) for a in arrays]
    header = dict(header)
    header["arrays"] = [[a.dtype.str, list(a.shape)] for a in parts]
    head = json.dumps(header, separators=(",", ":")).encode("utf-8")
    body = b"".join(a.tobytes() for a in parts)
    return PREFIX.pack(len(head), len(body)) + head + body


def unpack_arrays(header: dict[str, Any], body: bytearray | bytes) -> list[np.ndarray]:
    """The arrays a header describes, as writable arrays over the received body."""
    out = []
    offset = 0
    for dtype_str, shape in header.get("arrays", ()):
        dtype = np.dtype(dtype_str)
        if dtype.kind not in _ARRAY_KINDS:
            raise ValueError(f"refusing array of dtype {dtype_str}")
        count = 1
        for n in shape:
            count *= int(n)
        nbytes = count * dtype.itemsize
        if offset + nbytes > len(body):
            raise ValueError("frame body shorter than its header declares")
        if count == 0:
            out.append(np.empty(tuple(shape), dtype=dtype))
        else:
            out.append(np.frombuffer(body, dtype=dtype, count=count, offset=offset)
                       .reshape(tuple(shape)))
        offset += nbytes
    return out


def _read_exact(fd: int, n: int) -> bytearray | None:
    """Exactly n bytes from fd, or None at EOF (the other end is gone)."""
    buf = bytearray(n)
    view = memoryview(buf)
    got = 0
    while got < n:
        k = os.readv(fd, [view[got:]])
        if k == 0:
            return None
        got += k
    return buf


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


# --------------------------------------------------------------------------- plain values
_SKIP = object()


def _plain(value: Any) -> Any:
    """A JSON-safe copy of an info value, or _SKIP for objects with no plain form."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, str) or value is None:
        return value
    if isinstance(value, np.ndarray):
        if value.dtype.kind in _ARRAY_KINDS and value.size <= _INFO_ARRAY_LIMIT:
            return value.tolist()
        return _SKIP
    if isinstance(value, (list, tuple)):
        items = [_plain(v) for v in value]
        return _SKIP if any(v is _SKIP for v in items) else items
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            v = _plain(v)
            if v is not _SKIP:
                out[str(k)] = v
        return out
    return _SKIP


def _plain_info(info: Any) -> dict[str, Any]:
    plain = _plain(dict(info)) if isinstance(info, dict) else {}
    return plain if isinstance(plain, dict) else {}


def describe_space(space: Any) -> dict[str, Any]:
    """A Box or Discrete of gym or gymnasium as plain data (the parent rebuilds it)."""
    kind = type(space).__name__
    if kind == "Box":
        return {"type": "Box", "shape": [int(n) for n in space.shape],
                "dtype": np.dtype(space.dtype).name,
                "low": np.asarray(space.low, dtype=np.float64).ravel().tolist(),
                "high": np.asarray(space.high, dtype=np.float64).ravel().tolist()}
    if kind == "Discrete":
        return {"type": "Discrete", "n": int(space.n), "start": int(getattr(space, "start", 0))}
    raise TypeError(f"unsupported space {space!r}: the bridge carries Box and Discrete spaces")


# --------------------------------------------------------------------------- the env
# The original Engine seeds numpy's legacy RandomState with its seed plus the number of
# resets, which accepts only [0, 2**32); this many resets per seed stay inside it.
_ENGINE_RESET_ROOM = 2**20
_ENGINE_SEED_END = 2**32 - _ENGINE_RESET_ROOM


def legacy_engine_seed(seed: int) -> int:
    """A seed the original Safety Gym Engine can take for `seed`.

    safex's held-out evaluation layouts start at 2**32 (training draws 32-bit seeds), and the
    Engine adds one per reset, so both can leave its range. Seeds below the end of the
    room pass unchanged; the others are hashed into it by `SeedSequence`, which keeps
    distinct seeds apart (a clash with a training draw has a chance of about one in 2**32
    per pair) and is the same in every numpy since 1.17.
    """
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    if seed < _ENGINE_SEED_END:
        return seed
    state = np.random.SeedSequence(seed).generate_state(2, np.uint32)
    return int((int(state[0]) << 32 | int(state[1])) % _ENGINE_SEED_END)


def _version_tuple(text: str) -> tuple[int, ...]:
    parts = []
    for piece in text.split(".")[:2]:
        digits = "".join(c for c in piece if c.isdigit())
        parts.append(int(digits or 0))
    return tuple(parts)


class Served:
    """The env this child serves, with its API (old gym or gymnasium) detected once."""

    def __init__(self, request: dict[str, Any]) -> None:
        for module in request.get("imports", ()):
            importlib.import_module(module)
        env_id = request["env_id"]
        if ":" in env_id:  # "package.module:EnvId": import the package that registers it
            module, env_id = env_id.split(":", 1)
            importlib.import_module(module)
        self.env, self.library = self._make(env_id, request.get("kwargs") or {})
        name, version = self.library
        # gym >= 0.26 and gymnasium use reset(seed=) -> (obs, info) and the 5-tuple step.
        self.new_api = name == "gymnasium" or _version_tuple(version) >= (0, 26)
        self.obs_desc = describe_space(self.env.observation_space)
        self.act_desc = describe_space(self.env.action_space)
        unwrapped = getattr(self.env, "unwrapped", self.env)
        # The original Safety Gym ends every episode with done at num_steps (a time limit).
        self.safety_gym = type(unwrapped).__module__.startswith("safety_gym")

    @staticmethod
    def _make(env_id: str, kwargs: dict[str, Any]) -> tuple[Any, tuple[str, str]]:
        """gymnasium.make if gymnasium knows the id, else gym.make; errors name both tries."""
        errors = []
        for name in ("gymnasium", "gym"):
            try:
                lib = importlib.import_module(name)
            except ImportError as exc:
                errors.append(f"{name}: not importable ({exc})")
                continue
            try:
                lib.spec(env_id)
            except Exception as exc:
                errors.append(f"{name} {lib.__version__}: {exc}")
                continue
            return lib.make(env_id, **kwargs), (name, str(lib.__version__))
        raise LookupError(f"no registry in {sys.executable} knows {env_id!r}: "
                          + "; ".join(errors))

    def ready(self) -> dict[str, Any]:
        name, version = self.library
        limit = None
        spec = getattr(self.env, "spec", None)
        if spec is not None and getattr(spec, "max_episode_steps", None):
            limit = int(spec.max_episode_steps)
        if self.safety_gym:
            limit = int(self.env.unwrapped.num_steps)
        return {"ok": True, "protocol": PROTOCOL_VERSION, "library": name,
                "library_version": version, "new_api": self.new_api,
                "observation_space": self.obs_desc, "action_space": self.act_desc,
                "max_episode_steps": limit, "python": sys.version.split()[0],
                "numpy": np.__version__, "pid": os.getpid()}

    def _obs(self, obs: Any) -> np.ndarray:
        if self.obs_desc["type"] == "Discrete":
            return np.asarray(int(obs), dtype=np.int64)
        return np.asarray(obs, dtype=np.float64).ravel()

    def reset(self, request: dict[str, Any]) -> tuple[dict[str, Any], list[np.ndarray]]:
        seed = request.get("seed")
        if seed is not None and self.safety_gym:
            seed = legacy_engine_seed(int(seed))
        if seed is not None:
            self.env.action_space.seed(seed)
        if self.new_api:
            obs, info = self.env.reset(seed=seed, options=request.get("options"))
        else:
            if seed is not None:
                self.env.seed(seed)
            obs, info = self.env.reset(), {}
        return {"ok": True, "info": _plain_info(info)}, [self._obs(obs)]

    def step(self, action: np.ndarray) -> tuple[dict[str, Any], list[np.ndarray]]:
        if self.act_desc["type"] == "Discrete":
            action = int(action)
        result = self.env.step(action)
        if len(result) == 5:
            obs, reward, terminated, truncated, info = result
            terminated, truncated = bool(terminated), bool(truncated)
        else:
            obs, reward, done, info = result
            terminated, truncated = self._split_done(bool(done), info)
        if self.safety_gym and "cost_exception" in info:
            # A MujocoException step: the physics, not the task, ended the episode (safex's
            # envs report it the same way).
            info = dict(info)
            info["physics_unstable"] = True
        return ({"ok": True, "reward": float(reward), "terminated": terminated,
                 "truncated": truncated, "info": _plain_info(info)}, [self._obs(obs)])

    def _split_done(self, done: bool, info: Any) -> tuple[bool, bool]:
        """Old gym's single ``done`` as (terminated, truncated)."""
        if not done:
            return False, False
        if self.safety_gym:
            u = self.env.unwrapped
            if "cost_exception" in info:
                return False, True
            at_limit = u.steps >= u.num_steps
            # Early done is a goal that could not be resampled (or continue_goal off): the
            # task ended. At the limit both can hold on the same step, as in safex.
            return bool(info.get("goal_met", False)) or not at_limit, at_limit
        if isinstance(info, dict) and "TimeLimit.truncated" in info:
            truncated = bool(info["TimeLimit.truncated"])
            return not truncated, truncated
        return True, False

    def attr(self, request: dict[str, Any]) -> tuple[dict[str, Any], list[np.ndarray]]:
        """Read one attribute of the unwrapped env (for debugging and tests)."""
        value = getattr(getattr(self.env, "unwrapped", self.env), request["name"])
        if callable(value):
            raise TypeError(f"{request['name']!r} is a method; only attributes can be read")
        if isinstance(value, np.ndarray) and value.dtype.kind in _ARRAY_KINDS:
            return {"ok": True, "array": True}, [value]
        plain = _plain(value)
        if plain is _SKIP:
            raise TypeError(f"{request['name']!r} ({type(value).__name__}) has no plain form")
        return {"ok": True, "array": False, "value": plain}, []

    def close(self) -> None:
        try:
            self.env.close()
        except Exception:
            traceback.print_exc()


# --------------------------------------------------------------------------- main loop
def _watch_parent(fd: int) -> None:
    """Exit as soon as the parent's end of the death pipe closes (the parent died).

    The main loop notices a dead parent only when it next reads a request; this thread also
    catches a parent that dies while the env is busy or stuck.
    """
    try:
        while os.read(fd, 1):
            pass
    except OSError:
        pass
    if os.getpgrp() == os.getpid():  # our own session: take any grandchildren with us
        try:
            os.killpg(os.getpid(), 9)
        except OSError:
            pass
    os._exit(3)


def _protocol_fds() -> tuple[int, int]:
    """Private copies of stdin/stdout for frames; fd 1 then points at stderr.

    Old envs print (the original Safety Gym prints MujocoException to stdout); a print must
    never land in the frame stream.
    """
    fd_in, fd_out = os.dup(0), os.dup(1)
    os.dup2(2, 1)
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.close(devnull)
    sys.stdout = sys.stderr
    return fd_in, fd_out


def _handle(served: Served | None, header: dict[str, Any], arrays: list[np.ndarray]
            ) -> tuple[Served | None, dict[str, Any], list[np.ndarray]]:
    cmd = header.get("cmd")
    if cmd == "make":
        served = Served(header)
        return served, served.ready(), []
    if served is None:
        raise RuntimeError(f"{cmd!r} before make")
    if cmd == "step":
        reply, out = served.step(arrays[0])
    elif cmd == "reset":
        reply, out = served.reset(header)
    elif cmd == "attr":
        reply, out = served.attr(header)
    else:
        raise ValueError(f"unknown command {cmd!r}")
    return served, reply, out


def serve(fd_in: int, fd_out: int) -> int:
    """Answer requests until close or EOF; the exit code for the process."""
    served = None
    while True:
        prefix = _read_exact(fd_in, PREFIX.size)
        if prefix is None:
            break  # the parent closed our stdin or died
        head_len, body_len = PREFIX.unpack(prefix)
        payload = _read_exact(fd_in, head_len + body_len)
        if payload is None:
            break
        header = json.loads(bytes(payload[:head_len]).decode("utf-8"))
        if header.get("cmd") == "close":
            if served is not None:
                served.close()
            _write_all(fd_out, pack_frame({"ok": True}))
            return 0
        try:
            arrays = unpack_arrays(header, payload[head_len:])
            served, reply, out = _handle(served, header, arrays)
            frame = pack_frame(reply, out)
        except Exception as exc:
            frame = pack_frame({"ok": False, "error": f"{type(exc).__name__}: {exc}",
                                "traceback": traceback.format_exc()})
        try:
            _write_all(fd_out, frame)
        except OSError:
            break  # nobody is listening any more
    if served is not None:
        served.close()
    return 0


def main(argv: list[str]) -> int:
    if "--death-fd" in argv:
        fd = int(argv[argv.index("--death-fd") + 1])
        threading.Thread(target=_watch_parent, args=(fd,), daemon=True).start()
    fd_in, fd_out = _protocol_fds()
    return serve(fd_in, fd_out)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
