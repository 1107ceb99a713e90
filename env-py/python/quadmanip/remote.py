"""Remote environments over gRPC (``quadmanip-server``), with the same Gymnasium and SB3
interfaces as the in-process ones::

    venv = quadmanip.remote.make_vec("127.0.0.1:50051", "quadmanip/Reach-v1", num_envs=256)
    sb3_env = quadmanip.remote.make_sb3_vec_env("127.0.0.1:50051", "Reach-v1", num_envs=16)

A session with a batch of envs lives on the server for as long as the env object (``close()``
ends it). Seeds, steps and rewards are bitwise identical to the in-process path. Tensors
travel as packed little-endian bytes. A token is sent as ``authorization: Bearer <token>``.
"""

from __future__ import annotations

import json
import math
import os
import queue
import threading
import time
from typing import TYPE_CHECKING, Any

import grpc
import numpy as np

from . import _checks, _outputs, errors
from ._proto.quadmanip.v1 import env_pb2 as pb
from ._proto.quadmanip.v1 import env_pb2_grpc as pb_grpc
from .asynchronous import AsyncVecEnv
from .env import QuadmanipVectorEnv, _config_json, _task_id

if TYPE_CHECKING:
    from .sb3 import QuadmanipSB3VecEnv

_DTYPES = {"float32": np.float32, "float64": np.float64, "bool": np.bool_, "int8": np.int8, "uint8": np.uint8}
MAX_MESSAGE_BYTES = 64 << 20


def _array(t: pb.Tensor) -> np.ndarray:
    dt = _DTYPES.get(t.dtype)
    if dt is None:
        raise errors.RemoteError(f"server sent a tensor of unknown dtype {t.dtype!r}", "INTERNAL")
    a = np.frombuffer(t.data, dtype=np.dtype(dt).newbyteorder("<"))
    return a.reshape(tuple(t.shape)).astype(dt, copy=True)


def _tensor(a: np.ndarray) -> pb.Tensor:
    a = np.ascontiguousarray(a, dtype="<f4")
    return pb.Tensor(dtype="float32", shape=list(a.shape), data=a.tobytes())


# google.rpc.ErrorInfo reasons the server sends (quadmanip_server::ErrorKind) → exceptions.
_KINDS: dict[str, type[errors.QuadmanipError]] = {
    "INVALID_CONFIG": errors.ConfigError,
    "INVALID_INPUT": errors.InvalidInputError,
    "UNREACHABLE": errors.UnreachableError,
    "DIVERGED": errors.SimulationError,
}


def _details(e: grpc.RpcError) -> tuple[str | None, str | None]:
    """The ``ErrorInfo.reason`` and the first ``BadRequest`` field of a failed call's
    ``google.rpc.Status`` details (``grpc-status-details-bin``), if any."""
    raw = dict(e.trailing_metadata() or ()).get("grpc-status-details-bin")
    if not raw:
        return None, None
    from google.rpc import error_details_pb2, status_pb2

    reason = field = None
    for d in status_pb2.Status.FromString(raw).details:
        if d.Is(error_details_pb2.ErrorInfo.DESCRIPTOR):
            info = error_details_pb2.ErrorInfo()
            d.Unpack(info)
            reason = info.reason
        elif d.Is(error_details_pb2.BadRequest.DESCRIPTOR):
            bad = error_details_pb2.BadRequest()
            d.Unpack(bad)
            if bad.field_violations:
                field = bad.field_violations[0].field
    return reason, field


def _raise(e: grpc.RpcError) -> None:
    """Raises the exception of a failed call, chosen by its status code and typed details."""
    code = e.code()
    msg = e.details() or str(code)
    if code == grpc.StatusCode.UNAUTHENTICATED:
        raise errors.AuthenticationError(msg, code.name) from None
    if code in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED):
        raise errors.ServerUnavailableError(msg, code.name) from None
    reason, field = _details(e)
    cls = _KINDS.get(reason or "")
    if cls is None and code == grpc.StatusCode.INVALID_ARGUMENT:
        cls = errors.InvalidInputError
    if cls is not None:
        err = cls(msg)
        err.field = field
        raise err from None
    raise errors.RemoteError(msg, code.name) from None


def _pump(responses: Any, inbox: queue.Queue) -> None:
    """Hands a stream's responses (then an error or ``None`` at its end) to ``inbox``."""
    try:
        for r in responses:
            inbox.put(r)
    except grpc.RpcError as e:
        inbox.put(e)
    inbox.put(None)


class _Stream:
    """A bidirectional call whose responses a reader thread hands over, so that every wait for
    one is bounded by ``timeout`` (a stream has no per-message deadline of its own). The reader
    holds the call and the inbox, not the env, so that an env dropped without ``close()`` is
    still collected (its ``__del__`` ends the stream)."""

    def __init__(self, method: Any, metadata: tuple, timeout: float | None) -> None:
        self._requests: queue.Queue = queue.Queue()
        self._inbox: queue.Queue = queue.Queue()
        self._timeout = timeout
        self._responses = method(iter(self._requests.get, None), metadata=metadata)
        reader = threading.Thread(
            target=_pump, args=(self._responses, self._inbox), name="quadmanip-stream", daemon=True
        )
        reader.start()

    def put(self, request: Any) -> None:
        self._requests.put(request)

    def get(self, what: str) -> Any:
        """The next response; a server that stays silent for ``timeout`` ends the stream and
        raises :class:`~quadmanip.errors.ServerUnavailableError`."""
        try:
            got = self._inbox.get(timeout=self._timeout)
        except queue.Empty:
            self._responses.cancel()
            raise errors.ServerUnavailableError(
                f"no {what} within {self._timeout} s (the stream is closed)", "DEADLINE_EXCEEDED"
            ) from None
        if isinstance(got, grpc.RpcError):
            _raise(got)
        if got is None:
            raise errors.RemoteError("the server ended the stream", "CANCELLED")
        return got

    def end(self) -> None:
        self._requests.put(None)


def _connect(
    address: str, root_certificates: bytes | None, token: str | None, timeout: float | None
) -> tuple[grpc.Channel, pb_grpc.EnvServiceStub, tuple]:
    """A channel to ``address``, its stub and the call metadata (the bearer token)."""
    if timeout is not None and (
        isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not 0 < timeout < math.inf
    ):
        raise errors.ConfigError(f"invalid configuration: `timeout`: must be > 0 s or None, got {timeout!r}")
    opts = [
        ("grpc.max_send_message_length", MAX_MESSAGE_BYTES),
        ("grpc.max_receive_message_length", MAX_MESSAGE_BYTES),
    ]
    if root_certificates is not None:
        creds = grpc.ssl_channel_credentials(root_certificates=root_certificates)
        channel = grpc.secure_channel(address, creds, options=opts)
    else:
        channel = grpc.insecure_channel(address, options=opts)
    token = token if token is not None else os.environ.get("QUADMANIP_TOKEN")
    md = (("authorization", f"Bearer {token}"),) if token else ()
    return channel, pb_grpc.EnvServiceStub(channel), md


def _spec_dict(spec: pb.Spec) -> dict[str, Any]:
    """A ``Spec`` message as the native ``spec_json()`` has it."""
    return {
        "task": spec.task,
        "action_mode": spec.action_mode,
        "obs_dim": spec.observation.shape[0],
        "act_dim": spec.action.shape[0],
        "obs_names": list(spec.obs_names),
        "action_names": list(spec.action_names),
        "obs_low": list(spec.observation.low),
        "obs_high": list(spec.observation.high),
        "control_dt": spec.control_dt,
        "max_steps": spec.max_steps,
        "reward_terms": list(spec.reward_terms),
    }


class RemoteBatch:
    """A server-side batch with the interface of the native ``VecEnv``."""

    def __init__(
        self,
        address: str,
        task: str,
        action_mode: str = "dob",
        num_envs: int = 1,
        seed: int = 0,
        autoreset: str = "next_step",
        config_json: str = "{}",
        token: str | None = None,
        timeout: float | None = 60.0,
        streaming: bool = False,
        root_certificates: bytes | None = None,
        reconnect: bool = False,
    ) -> None:
        self._channel, self._stub, self._md = _connect(address, root_certificates, token, timeout)
        self._timeout = timeout
        self._reconnect = bool(reconnect)
        self._pending_reset: _outputs.Outputs | None = None
        self._create_request = pb.CreateSessionRequest(
            task=task,
            action_mode=action_mode,
            num_envs=int(num_envs),
            seed=int(seed),
            autoreset=autoreset,
            config_json=config_json,
        )
        spec = self._call(self._stub.CreateSession, self._create_request)
        self._id = spec.session_id
        self.num_envs = spec.num_envs
        self.autoreset = spec.autoreset
        self.obs_dim = spec.observation.shape[0]
        self.act_dim = spec.action.shape[0]
        self._spec = _spec_dict(spec)
        self._config = spec.config_json
        self._out = self._after_reset(
            np.zeros((self.num_envs, self.obs_dim), np.float32), np.zeros((self.num_envs, self.act_dim), np.float32)
        )
        self._closed = False
        # Streaming: one bidirectional StreamStep call carries every step (no per-call
        # set-up); the server closes the session when the stream ends.
        self._stream = _Stream(self._stub.StreamStep, self._md, timeout) if streaming else None

    def _call(self, fn, req):
        if getattr(self, "_closed", False):
            raise errors.RemoteError("this remote env is closed", "CANCELLED")
        try:
            return fn(req, metadata=self._md, timeout=self._timeout)
        except grpc.RpcError as e:
            _raise(e)

    # -- the native interface -------------------------------------------------------------
    def spec_json(self) -> str:
        return json.dumps(self._spec)

    def config_json(self) -> str:
        return self._config

    def _after_reset(self, obs: np.ndarray, ref: np.ndarray) -> _outputs.Outputs:
        """The outputs right after a reset, as the native batch has them."""
        n = self.num_envs
        return {
            "obs": obs,
            "rewards": np.zeros(n),
            "terminated": np.zeros(n, bool),
            "truncated": np.zeros(n, bool),
            "final_obs": np.zeros_like(obs),
            "has_final": np.zeros(n, bool),
            "was_reset": np.zeros(n, bool),
            "reward_terms": np.zeros((n, len(self._spec["reward_terms"]))),
            "termination_codes": np.full(n, -1, np.int8),
            "success": np.zeros(n, bool),
            "pos_err": np.zeros(n),
            "ori_err": np.zeros(n),
            "episode_stats": np.full((n, len(_outputs.EPISODE_FIELDS)), np.nan),
            "reference_action": ref,
        }

    def reset(self, seed: int | None = None, mask: np.ndarray | None = None) -> _outputs.Outputs:
        req = pb.ResetRequest(session_id=self._id, mask=[] if mask is None else [bool(m) for m in mask])
        if seed is not None:
            req.seed = int(seed)
        r = self._call(self._stub.Reset, req)
        self._out = self._after_reset(_array(r.obs), _array(r.reference_action))
        return self._out

    def _reopen(self) -> None:
        """Creates the session again (on a restarted server at the same address), retrying for
        up to ``timeout``; the stream too when streaming."""
        deadline = time.monotonic() + (self._timeout if self._timeout is not None else 60.0)
        while True:
            try:
                spec = self._call(self._stub.CreateSession, self._create_request)
                break
            except errors.ServerUnavailableError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)
        self._id = spec.session_id
        if self._stream is not None:
            self._stream = _Stream(self._stub.StreamStep, self._md, self._timeout)

    def _interrupted(self) -> _outputs.Outputs:
        """The outputs of a step the server died in: every episode ends truncated at the last
        observation (no reward), and the new session's first episodes begin as the auto-reset
        mode says (same step: in these outputs; next step: on the next step; disabled: at the
        next reset)."""
        self._reopen()
        last = self._out
        r = self._call(self._stub.Reset, pb.ResetRequest(session_id=self._id))
        fresh = self._after_reset(_array(r.obs), _array(r.reference_action))
        out = dict(fresh, obs=last["obs"], reference_action=last["reference_action"])
        out["truncated"] = np.ones(self.num_envs, bool)
        if self.autoreset == "same_step":
            out.update(obs=fresh["obs"], reference_action=fresh["reference_action"])
            out["final_obs"], out["has_final"] = last["obs"], np.ones(self.num_envs, bool)
        elif self.autoreset == "next_step":
            self._pending_reset = dict(fresh, was_reset=np.ones(self.num_envs, bool))
        return out

    def step(self, actions: np.ndarray) -> _outputs.Outputs:
        if self._pending_reset is not None:
            # The step after an interruption resets (next_step mode): the action is not used.
            self._out, self._pending_reset = self._pending_reset, None
            return self._out
        try:
            return self._step(actions)
        except errors.ServerUnavailableError:
            if not self._reconnect:
                raise
            self._closed = False
            self._out = self._interrupted()
            return self._out

    def _step(self, actions: np.ndarray) -> _outputs.Outputs:
        req = pb.StepRequest(session_id=self._id, actions=_tensor(actions))
        if self._stream is not None:
            if self._closed:
                raise errors.RemoteError("this remote env is closed", "CANCELLED")
            self._stream.put(req)
            try:
                r = self._stream.get("step response")
            except errors.ServerUnavailableError:
                if not self._reconnect:
                    self._closed = True
                    self._channel.close()
                raise
        else:
            r = self._call(self._stub.Step, req)
        # Decoded once: every column the core declares, by its name.
        self._out = {name: _array(getattr(r, name)) for name in _outputs.COLUMNS}
        return self._out

    def outputs(self) -> _outputs.Outputs:
        return self._out

    def observations(self) -> np.ndarray:
        return self._out["obs"].copy()

    def reference_actions(self) -> np.ndarray:
        return self._out["reference_action"].copy()

    def render(self, index: int = 0, width: int = 480, height: int = 360) -> np.ndarray:
        t = self._call(
            self._stub.Render,
            pb.RenderRequest(session_id=self._id, index=int(index), width=int(width), height=int(height)),
        )
        return _array(t)

    def close(self) -> None:
        if getattr(self, "_closed", True):
            return
        self._closed = True
        if self._stream is not None:
            self._stream.end()  # ends the stream, which closes the session
        try:
            self._stub.CloseSession(pb.SessionRef(session_id=self._id), metadata=self._md, timeout=5.0)
        except grpc.RpcError:
            pass
        self._channel.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


class RemoteAsyncBatch:
    """A server-side asynchronous batch (``EnvService.AsyncStep``, one stream that is the
    batch) with the interface of the native ``AsyncVecEnv``. Misuse that would end the stream
    (an env sent twice, an env in flight, a non-finite action) is refused here, before sending."""

    def __init__(
        self,
        address: str,
        task: str,
        action_mode: str = "dob",
        num_envs: int = 1,
        batch_size: int | None = None,
        seed: int = 0,
        config_json: str = "{}",
        token: str | None = None,
        timeout: float | None = 60.0,
        threads: int | None = None,
        root_certificates: bytes | None = None,
    ) -> None:
        self._closed = True
        self._channel, stub, md = _connect(address, root_certificates, token, timeout)
        self._stream = _Stream(stub.AsyncStep, md, timeout)
        session = pb.CreateSessionRequest(
            task=task, action_mode=action_mode, num_envs=int(num_envs), seed=int(seed), config_json=config_json
        )
        self._stream.put(
            pb.AsyncRequest(
                create=pb.AsyncCreate(session=session, batch_size=int(batch_size or 0), threads=int(threads or 0))
            )
        )
        self._closed = False
        spec = self._get("spec").spec
        self.num_envs = spec.num_envs
        self.batch_size = int(batch_size or spec.num_envs)
        self._spec = _spec_dict(spec)
        self._config = spec.config_json
        self._in_flight = np.zeros(self.num_envs, bool)

    def _get(self, what: str) -> Any:
        if self._closed:
            raise errors.RemoteError("this remote env is closed", "CANCELLED")
        try:
            return self._stream.get(what)
        except errors.QuadmanipError:
            self.close()  # the stream has ended
            raise

    def _refuse(self, name: str, reason: str) -> errors.QuadmanipError:
        return _checks._fail(errors.InvalidInputError, name, reason)

    def spec_json(self) -> str:
        return json.dumps(self._spec)

    def config_json(self) -> str:
        return self._config

    def async_reset(self, seed: int | None = None) -> None:
        if self._in_flight.any():
            raise self._refuse(
                "async_reset", f"{int(self._in_flight.sum())} envs are in flight; a remote batch resets with none"
            )
        req = pb.AsyncReset() if seed is None else pb.AsyncReset(seed=int(seed))
        self._stream.put(pb.AsyncRequest(reset=req))
        self._in_flight[:] = True

    def send(self, actions: np.ndarray, env_id: np.ndarray) -> None:
        ids = np.asarray(env_id, np.int64)
        if ((ids < 0) | (ids >= self.num_envs)).any():
            raise self._refuse("env_id", f"not an env: {ids[(ids < 0) | (ids >= self.num_envs)][0]}")
        if len(np.unique(ids)) != len(ids):
            raise self._refuse("env_id", "an env appears twice")
        if self._in_flight[ids].any():
            i = int(ids[self._in_flight[ids]][0])
            raise self._refuse("env_id", f"env {i} is in flight: recv it before sending it an action")
        if not np.isfinite(actions).all():
            raise self._refuse("actions", "non-finite value")
        self._stream.put(pb.AsyncRequest(send=pb.AsyncSend(env_ids=ids.tolist(), actions=_tensor(actions))))
        self._in_flight[ids] = True

    def recv(self) -> _outputs.Outputs:
        n = int(self._in_flight.sum())
        if n < self.batch_size:
            raise self._refuse(
                "recv", f"would wait forever: {n} envs are in flight and a batch is {self.batch_size}; send first"
            )
        r = self._get("batch")
        out = {name: _array(getattr(r.batch, name)) for name in _outputs.COLUMNS}
        out["env_id"] = ids = np.asarray(r.env_ids, np.int64)
        self._in_flight[ids] = False
        return out

    def close(self) -> None:
        if getattr(self, "_closed", True):
            return
        self._closed = True
        self._stream.end()  # the batch lives as long as its stream
        self._channel.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


def make_async(
    address: str,
    env_id: str = "quadmanip/Reach-v1",
    num_envs: int = 1,
    batch_size: int | None = None,
    action_mode: str = "dob",
    seed: int = 0,
    token: str | None = None,
    threads: int | None = None,
    root_certificates: bytes | None = None,
    timeout: float | None = 60.0,
    **config: Any,
) -> AsyncVecEnv:
    """A remote asynchronous batch (:func:`quadmanip.make_async` semantics: ``send``/``recv``,
    ``info["env_id"]``) over one ``AsyncStep`` stream; the server's worker threads (``threads``,
    default one per core there) step each env as its action arrives. Every wait for a batch is
    bounded by ``timeout``. Env ``i``'s rollout is bit for bit the in-process one's."""
    backend = RemoteAsyncBatch(
        address,
        _task_id(env_id),
        action_mode,
        num_envs,
        batch_size,
        seed,
        _config_json(config),
        token,
        timeout=timeout,
        threads=threads,
        root_certificates=root_certificates,
    )
    return AsyncVecEnv(env_id, num_envs=num_envs, batch_size=batch_size, action_mode=action_mode, _backend=backend)


def make_vec(
    address: str,
    env_id: str = "quadmanip/Reach-v1",
    num_envs: int = 1,
    action_mode: str = "dob",
    autoreset_mode: str = "next_step",
    seed: int = 0,
    token: str | None = None,
    render_mode: str | None = None,
    streaming: bool = False,
    root_certificates: bytes | None = None,
    timeout: float | None = 60.0,
    reconnect: bool = False,
    **config: Any,
) -> QuadmanipVectorEnv:
    """A remote batch as a :class:`gymnasium.vector.VectorEnv` (same semantics as ``gym.make_vec``);
    ``streaming=True`` steps over one bidirectional stream instead of unary calls. Every call,
    and every streamed step, waits at most ``timeout`` seconds (``None``: forever) and then
    raises :class:`~quadmanip.errors.ServerUnavailableError`. With ``reconnect=True`` a step
    that finds the server gone creates the session again (waiting up to ``timeout`` for a
    server at the same address) and returns every episode as truncated."""
    backend = RemoteBatch(
        address,
        _task_id(env_id),
        action_mode,
        num_envs,
        seed,
        autoreset_mode,
        _config_json(config),
        token,
        timeout=timeout,
        streaming=streaming,
        root_certificates=root_certificates,
        reconnect=reconnect,
    )
    return QuadmanipVectorEnv(
        task=env_id,
        num_envs=num_envs,
        action_mode=action_mode,
        autoreset_mode=autoreset_mode,
        render_mode=render_mode,
        _backend=backend,
    )


def make_sb3_vec_env(
    address: str,
    env_id: str = "quadmanip/Reach-v1",
    num_envs: int = 1,
    action_mode: str = "dob",
    seed: int = 0,
    token: str | None = None,
    render_mode: str | None = None,
    root_certificates: bytes | None = None,
    timeout: float | None = 60.0,
    reconnect: bool = False,
    stagger: str | None = None,
    **config: Any,
) -> QuadmanipSB3VecEnv:
    """A remote batch as an SB3 ``VecEnv`` (same-step reset, like :func:`quadmanip.sb3.make_vec_env`);
    ``timeout`` and ``reconnect`` as :func:`make_vec` takes them, ``stagger`` as
    :class:`quadmanip.sb3.QuadmanipSB3VecEnv`."""
    backend = RemoteBatch(
        address,
        _task_id(env_id),
        action_mode,
        num_envs,
        seed,
        "same_step",
        _config_json(config),
        token,
        timeout=timeout,
        root_certificates=root_certificates,
        reconnect=reconnect,
    )
    from .sb3 import QuadmanipSB3VecEnv

    return QuadmanipSB3VecEnv(
        task=env_id,
        num_envs=num_envs,
        action_mode=action_mode,
        seed=seed,
        render_mode=render_mode,
        stagger=stagger,
        _backend=backend,
    )


__all__ = ["RemoteAsyncBatch", "RemoteBatch", "make_async", "make_vec", "make_sb3_vec_env"]
