"""Python ↔ gRPC ↔ Rust: remote vector envs against the in-process ones, errors, load,
graceful shutdown, and SB3 training through the remote VecEnv."""

import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import quadmanip
from quadmanip import errors, remote


def test_remote_is_bitwise_identical_to_in_process(server):
    kw = dict(num_envs=4, action_mode="motor", autoreset_mode="same_step")
    rv = remote.make_vec(server.address, "quadmanip/PickPlace-v1", **kw)
    lv = gym.make_vec("quadmanip/PickPlace-v1", vectorization_mode="vector_entry_point", **kw)
    ro, _ = rv.reset(seed=21)
    lo, _ = lv.reset(seed=21)
    assert ro.tobytes() == lo.tobytes()
    rng = np.random.default_rng(0)
    for k in range(80):
        a = rng.uniform(-1, 1, (4, 7)).astype(np.float32) if k % 2 else lv.unwrapped.reference_actions()
        r = rv.step(a)
        loc = lv.step(a)
        for x, y in zip(r[:4], loc[:4]):
            assert x.tobytes() == y.tobytes()
        assert r[4].keys() == loc[4].keys()
        assert r[4]["reference_action"].tobytes() == loc[4]["reference_action"].tobytes()
    frame = rv.unwrapped.render_env(0)
    assert frame.shape == (360, 480, 3)
    # Saved states live with the batch: a remote one refuses them by type (pickling too).
    with pytest.raises(quadmanip.errors.QuadmanipError, match="remote"):
        rv.unwrapped.get_state()
    with pytest.raises(quadmanip.errors.QuadmanipError, match="remote"):
        pickle.dumps(rv.unwrapped)
    rv.close()


def test_remote_errors_are_typed(server, make_server):
    rv = remote.make_vec(server.address, "Reach-v1", num_envs=2)
    rv.reset(seed=0)
    with pytest.raises(errors.InvalidInputError):  # refused before it is sent
        rv.step(np.zeros((2, 5), np.float32))
    # The server's refusals arrive typed by their google.rpc details, with the field as data.
    with pytest.raises(errors.InvalidInputError) as e:
        rv.unwrapped._native.step(np.zeros((2, 5), np.float32))
    assert e.value.field == "actions.shape"
    with pytest.raises(errors.InvalidInputError, match="actions") as e:
        rv.step(np.full((2, 6), np.nan, np.float32))
    assert e.value.field == "actions"
    with pytest.raises(errors.ConfigError, match="reach.pos_tolx") as e:
        remote.make_vec(server.address, "Reach-v1", reach={"pos_tolx": 1})
    assert e.value.field == "reach.pos_tolx"
    with pytest.raises(errors.InvalidInputError, match="task") as e:
        remote.make_vec(server.address, "Fly-v0")
    assert e.value.field == "task"
    # The session disappears on the server (closed elsewhere, or idle): NOT_FOUND.
    b = rv.unwrapped._native
    b._stub.CloseSession(remote.pb.SessionRef(session_id=b._id))
    with pytest.raises(errors.RemoteError) as e:
        rv.step(np.zeros((2, 6), np.float32))
    assert e.value.code == "NOT_FOUND"
    rv.close()
    with pytest.raises(errors.RemoteError) as e:
        rv.step(np.zeros((2, 6), np.float32))
    assert e.value.code == "CANCELLED"
    with pytest.raises(errors.RemoteError) as e:
        remote.make_vec(server.address, "Reach-v1", num_envs=100_000)
    assert e.value.code == "RESOURCE_EXHAUSTED"
    secured = make_server(env={"QUADMANIP_TOKEN": "tok"})
    with pytest.raises(errors.AuthenticationError):
        remote.make_vec(secured.address, "Reach-v1", token="bad")
    ok = remote.make_vec(secured.address, "Reach-v1", token="tok")
    ok.reset(seed=1)
    ok.close()


def test_sb3_ppo_trains_through_the_remote_vecenv(server):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    torch.set_num_threads(1)
    venv = VecMonitor(remote.make_sb3_vec_env(server.address, "Reach-v1", num_envs=8, seed=0))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=256, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=1024)
    local = quadmanip.sb3.make_vec_env("Reach-v1", num_envs=8, seed=0)
    remote_env = remote.make_sb3_vec_env(server.address, "Reach-v1", num_envs=8, seed=0)
    assert np.array_equal(local.reset(), remote_env.reset())
    remote_env.close()
    venv.close()


LOAD_SECONDS = float(os.environ.get("QUADMANIP_LOAD_SECONDS", "30"))


def test_32_concurrent_clients_see_no_error_and_memory_stays_flat(server):
    deadline_warm = time.monotonic() + 0.25 * LOAD_SECONDS
    deadline = time.monotonic() + LOAD_SECONDS
    failures, counts = [], [0] * 32
    samples = []

    def client(i):
        try:
            v = remote.make_vec(server.address, "Reach-v1", num_envs=4, seed=i)
            v.reset(seed=i)
            while time.monotonic() < deadline:
                v.step(v.unwrapped.reference_actions())
                counts[i] += 1
            v.close()
        except Exception as e:  # noqa: BLE001 - collected and reported below
            failures.append(repr(e))

    threads = [threading.Thread(target=client, args=(i,)) for i in range(32)]
    for t in threads:
        t.start()
    while time.monotonic() < deadline:
        time.sleep(min(1.0, LOAD_SECONDS / 10))
        samples.append((time.monotonic() >= deadline_warm, server.rss_kib()))
    for t in threads:
        t.join(120)
    assert not failures, failures[:3]
    assert min(counts) > 0
    warm = [r for w, r in samples if w]
    assert warm, samples
    growth = max(warm) - warm[0]
    assert growth < 16 * 1024, f"server RSS grew by {growth} KiB under steady load: {samples}"


def test_sigterm_during_load_ends_cleanly(make_server):
    srv = make_server()
    v = remote.make_vec(srv.address, "Reach-v1", num_envs=256)
    v.reset(seed=0)
    stop = threading.Event()
    results = []

    def load():
        while not stop.is_set():
            try:
                v.step(v.unwrapped.reference_actions())
                results.append("ok")
            except errors.QuadmanipError as e:
                results.append(type(e).__name__)
                return

    t = threading.Thread(target=load)
    t.start()
    time.sleep(1.0)
    srv.proc.send_signal(signal.SIGTERM)
    code = srv.proc.wait(30)
    stop.set()
    t.join(30)
    assert code == 0
    assert results.count("ok") > 0
    # After shutdown the client gets a typed error, not a hang or a crash.
    assert results[-1] in ("ok", "ServerUnavailableError", "RemoteError")


def test_tls_and_token_together(make_server, tmp_path):
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(
        [
            "openssl",
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-days",
            "1",
            "-subj",
            "/CN=localhost",
            "-addext",
            "subjectAltName=IP:127.0.0.1,DNS:localhost",
            "-keyout",
            str(key),
            "-out",
            str(cert),
        ],
        check=True,
        capture_output=True,
    )
    srv = make_server("--tls-cert", str(cert), "--tls-key", str(key), env={"QUADMANIP_TOKEN": "t"})
    v = remote.make_vec(srv.address, "Reach-v1", num_envs=2, token="t", root_certificates=cert.read_bytes())
    o, _ = v.reset(seed=3)
    local = gym.make_vec("quadmanip/Reach-v1", num_envs=2, vectorization_mode="vector_entry_point")
    assert o.tobytes() == local.reset(seed=3)[0].tobytes()
    v.close()
    # A plaintext client cannot talk to the TLS server.
    with pytest.raises(errors.RemoteError):
        remote.make_vec(srv.address, "Reach-v1", token="t")


def test_a_client_killed_mid_stream_frees_its_session(server):
    import grpc

    child = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, numpy as np\n"
            "from quadmanip import remote\n"
            f"v = remote.make_vec({server.address!r}, 'Reach-v1', num_envs=2, streaming=True)\n"
            "v.reset(seed=0)\n"
            "print(v.unwrapped._native._id, flush=True)\n"
            "while True:\n"
            "    v.step(np.zeros((2, 6), np.float32))\n",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    session = child.stdout.readline().strip()
    assert session
    time.sleep(0.5)
    child.send_signal(signal.SIGKILL)
    child.wait(10)
    stub = remote.pb_grpc.EnvServiceStub(grpc.insecure_channel(server.address))
    for _ in range(100):
        try:
            stub.GetSpec(remote.pb.SessionRef(session_id=session), timeout=2)
        except grpc.RpcError as e:
            assert e.code() == grpc.StatusCode.NOT_FOUND
            break
        time.sleep(0.05)
    else:
        pytest.fail("the killed client's session is still open")


def test_python_reflection_client_lists_every_service(server):
    # grpcio-reflection speaks grpc.reflection.v1alpha only; the server serves v1 too.
    import grpc
    from google.protobuf.descriptor_pool import DescriptorPool
    from grpc_reflection.v1alpha.proto_reflection_descriptor_database import ProtoReflectionDescriptorDatabase

    with grpc.insecure_channel(server.address) as channel:
        db = ProtoReflectionDescriptorDatabase(channel)
        services = set(db.get_services())
        assert {
            "quadmanip.v1.EnvService",
            "dm_env_rpc.v1.Environment",
            "grpc.health.v1.Health",
            "grpc.reflection.v1.ServerReflection",
            "grpc.reflection.v1alpha.ServerReflection",
        } <= services, services
        pool = DescriptorPool(db)
        step = pool.FindServiceByName("quadmanip.v1.EnvService").methods_by_name["Step"]
        assert step.input_type.full_name == "quadmanip.v1.StepRequest"
        assert pool.FindServiceByName("grpc.health.v1.Health").methods_by_name["Check"]


@pytest.mark.parametrize("streaming", [False, True])
def test_a_server_that_stops_answering_raises_after_the_timeout(make_server, streaming):
    srv = make_server()
    with pytest.raises(errors.ConfigError, match="`timeout`"):
        remote.make_vec(srv.address, "quadmanip/Reach-v1", timeout=-1.0)
    venv = remote.make_vec(srv.address, "quadmanip/Reach-v1", num_envs=2, streaming=streaming, timeout=1.0)
    venv.reset(seed=0)
    venv.step(venv.unwrapped.reference_actions())
    os.kill(srv.proc.pid, signal.SIGSTOP)
    # Step only once every server thread has stopped: `kill` returns before a busy machine has
    # stopped them (CI once saw the step answered, with two trainings beside it).
    stopped_by = time.monotonic() + 10.0
    while not all(
        t.joinpath("stat").read_text().rsplit(")", 1)[1].split()[0] == "T"
        for t in Path(f"/proc/{srv.proc.pid}/task").iterdir()
    ):
        assert time.monotonic() < stopped_by, "the server did not stop"
        time.sleep(0.001)
    try:
        t0 = time.monotonic()
        with pytest.raises(errors.ServerUnavailableError):
            venv.step(venv.unwrapped.reference_actions())
        waited = time.monotonic() - t0
        assert 0.9 <= waited < 10.0, waited
    finally:
        os.kill(srv.proc.pid, signal.SIGCONT)
    venv.close()


@pytest.mark.parametrize("streaming", [False, True])
def test_a_killed_server_is_reported_in_time_and_reconnect_resumes_on_its_restart(make_server, streaming):
    srv = make_server()
    addr = srv.address
    zeros = np.zeros((2, 6), np.float32)
    plain = remote.make_vec(addr, "Reach-v1", num_envs=2, streaming=streaming, timeout=5.0)
    again = remote.make_vec(addr, "Reach-v1", num_envs=2, streaming=streaming, timeout=20.0, reconnect=True)
    for v in (plain, again):
        v.reset(seed=0)
        v.step(zeros)
    before = again.step(zeros)[0]
    srv.proc.send_signal(signal.SIGKILL)
    srv.proc.wait(10)
    t0 = time.monotonic()
    with pytest.raises(errors.ServerUnavailableError):
        plain.step(zeros)
    assert time.monotonic() - t0 < 5.0
    # The server comes back on the same address while the reconnecting client waits for it.
    restarted = threading.Timer(1.0, lambda: make_server(addr=addr))
    restarted.start()
    obs, rew, term, trunc, _ = again.step(zeros)
    restarted.join()
    assert trunc.all() and not term.any() and (rew == 0).all()
    assert obs.tobytes() == before.tobytes()  # the interrupted episodes end where they were
    obs, _, _, _, info = again.step(zeros)  # next_step mode: this step resets
    assert info["autoreset"].all() and again.observation_space.contains(obs)
    obs, rew, term, trunc, _ = again.step(zeros)
    assert np.isfinite(rew).all() and not trunc.any()
    again.close()


def test_a_dropped_streaming_batch_is_collected_and_frees_its_session(server):
    import gc
    import weakref

    b = remote.RemoteBatch(server.address, "Reach-v1", num_envs=1, streaming=True, timeout=5.0)
    b.step(b.reference_actions())
    ref = weakref.ref(b)
    del b
    gc.collect()
    assert ref() is None, "the stream reader must not keep the batch alive"


def _async_rollouts(envs, steps: int) -> list[list[bytes]]:
    """Each env's observations over `steps` steps, its action a function of the env and its
    own step count (so the order envs come back in does not matter)."""
    n, ad = envs.num_envs, envs.single_action_space.shape[0]
    seen: list[list[bytes]] = [[] for _ in range(n)]
    envs.async_reset(seed=4)
    # Every received env gets its next action, so that a batch can always fill.
    while min(len(s) for s in seen) <= steps:
        obs, _, _, _, info = envs.recv()
        for row, i in enumerate(info["env_id"]):
            seen[i].append(obs[row].tobytes())
        acts = [np.random.default_rng([i, len(seen[i])]).uniform(-1, 1, ad) for i in info["env_id"]]
        envs.send(np.asarray(acts, np.float32), info["env_id"])
    for _ in range(n // envs.batch_size):  # every env is in flight: drain them all
        envs.recv()
    return [s[: steps + 1] for s in seen]


def test_remote_async_equals_in_process_async(server):
    kw = dict(num_envs=6, batch_size=2, action_mode="motor", episode_seconds=0.3)
    remote_envs = remote.make_async(server.address, "quadmanip/Reach-v1", threads=2, **kw)
    local = quadmanip.make_async("quadmanip/Reach-v1", threads=2, **kw)
    assert remote_envs.max_steps == local.max_steps == 15
    assert _async_rollouts(remote_envs, 40) == _async_rollouts(local, 40)
    # Misuse is refused before it is sent, and the stream goes on.
    remote_envs.send(np.zeros((1, 6), np.float32), [0])
    with pytest.raises(errors.InvalidInputError, match="in flight"):
        remote_envs.send(np.zeros((1, 6), np.float32), [0])
    with pytest.raises(errors.InvalidInputError, match="async_reset"):
        remote_envs.async_reset()
    with pytest.raises(errors.InvalidInputError, match="would wait forever"):
        remote_envs.recv()
    remote_envs.send(np.zeros((1, 6), np.float32), [1])
    assert sorted(remote_envs.recv()[4]["env_id"]) == [0, 1]
    with pytest.raises(errors.ConfigError, match="reach.pos_tolx"):
        remote.make_async(server.address, "Reach-v1", num_envs=2, reach={"pos_tolx": 1})
    remote_envs.close()


def test_the_remote_client_needs_neither_sb3_nor_torch():
    # quadmanip[remote] is grpcio + protobuf: importing the client (and making its envs) must
    # not pull in Stable-Baselines3 or torch.
    code = (
        "import sys\n"
        "from quadmanip import remote\n"
        "assert 'stable_baselines3' not in sys.modules and 'torch' not in sys.modules, sorted(sys.modules)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
