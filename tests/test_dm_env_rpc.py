"""dm_env_rpc v1 on quadmanip-server: DeepMind's own compliance suite (dm-env-rpc from PyPI,
all five base classes) against a live server, the adaptor's rollouts against the in-process
Gymnasium env bit for bit, and the quadmanip-specific settings and errors."""

import grpc
import gymnasium as gym
import numpy as np
import pytest
from dm_env_rpc.v1 import compliance, dm_env_adaptor, dm_env_rpc_pb2, error, tensor_utils
from dm_env_rpc.v1 import connection as dm_connection
from server_process import Server

import quadmanip  # noqa: F401  (registers the ids)

TASK = "Reach-v1"


@pytest.fixture(scope="module")
def live_server():
    s = Server()
    yield s
    s.terminate()


class _Live:
    """Gives each compliance test a fresh connection to the module's server."""

    address = ""

    @pytest.fixture(autouse=True)
    def _server(self, live_server):
        type(self).address = live_server.address

    def open(self):
        self._channel = grpc.insecure_channel(self.address)
        grpc.channel_ready_future(self._channel).result(timeout=10)
        self._connection = dm_connection.Connection(self._channel)

    def close(self):
        self._connection.close()
        self._channel.close()

    @property
    def connection(self):
        return self._connection

    def create(self, **settings):
        packed = {k: tensor_utils.pack_tensor(v) for k, v in {"task": TASK, **settings}.items()}
        return self._connection.send(dm_env_rpc_pb2.CreateWorldRequest(settings=packed)).world_name


INVALID_WORLD_SETTINGS = {
    "no_such_setting": tensor_utils.pack_tensor(123),
    "seed": tensor_utils.pack_tensor("zero"),
    "action_mode": tensor_utils.pack_tensor("warp"),
    "config": tensor_utils.pack_tensor("{not json"),
}


class TestCreateDestroyWorld(_Live, compliance.CreateDestroyWorld):
    required_world_settings = {"task": tensor_utils.pack_tensor(TASK)}
    invalid_world_settings = INVALID_WORLD_SETTINGS
    has_multiple_world_support = True

    def setUp(self):
        super().setUp()
        self.open()

    def tearDown(self):
        super().tearDown()
        self.close()


class _World(_Live):
    """A fresh connection and a world of `TASK` for each test; left and destroyed after it."""

    @property
    def world_name(self):
        return self._world

    def setUp(self):
        super().setUp()
        self.open()
        self._world = self.create()
        self.addCleanup(self._destroy)  # after every tearDown, the suite's own included

    def _destroy(self):
        self._connection.send(dm_env_rpc_pb2.LeaveWorldRequest())
        self._connection.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=self._world))
        self.close()

    def join_world(self):
        return self._connection.send(dm_env_rpc_pb2.JoinWorldRequest(world_name=self._world)).specs


class TestJoinLeaveWorld(_World, compliance.JoinLeaveWorld):
    invalid_join_settings = {"no_such_setting": tensor_utils.pack_tensor(1)}
    join_world = compliance.JoinLeaveWorld.join_world


class TestStep(_World, compliance.Step):
    def setUp(self):
        super().setUp()
        self._specs = self.join_world()

    @property
    def specs(self):
        return self._specs


class TestReset(_World, compliance.Reset):
    pass


class TestResetWorld(_World, compliance.ResetWorld):
    join_world = compliance.ResetWorld.join_world


def _adaptor(address, **settings):
    channel = grpc.insecure_channel(address)
    conn = dm_connection.Connection(channel)
    packed = {k: tensor_utils.pack_tensor(v) for k, v in settings.items()}
    world = conn.send(dm_env_rpc_pb2.CreateWorldRequest(settings=packed)).world_name
    specs = conn.send(dm_env_rpc_pb2.JoinWorldRequest(world_name=world)).specs
    return dm_env_adaptor.DmEnvAdaptor(conn, specs), conn, channel, world


@pytest.mark.parametrize("task, mode", [("Reach-v1", "dob"), ("PickPlace-v1", "motor")])
def test_adaptor_rollouts_equal_the_in_process_env(live_server, task, mode):
    """Two episodes (the second from the env's own stream), random and reference actions."""
    config = '{"episode_seconds": 1.0}'
    env, conn, channel, world = _adaptor(live_server.address, task=task, action_mode=mode, seed=7, config=config)
    local = gym.make(f"quadmanip/{task}", action_mode=mode, episode_seconds=1.0).unwrapped
    rng = np.random.default_rng(3)
    for episode in range(2):
        ts = env.reset()
        obs, info = local.reset(seed=7 if episode == 0 else None)
        assert ts.first()
        assert ts.observation["observation"].tobytes() == obs.tobytes()
        ref = info["reference_action"]
        assert ts.observation["reference_action"].tobytes() == ref.tobytes()
        steps = 0
        while True:
            a = rng.uniform(-1, 1, ref.shape).astype(np.float32) if steps % 2 else ref
            ts = env.step({"action": a})
            obs, r, term, trunc, info = local.step(a)
            ref = info["reference_action"]
            steps += 1
            assert ts.observation["observation"].tobytes() == obs.tobytes()
            assert ts.reward == r
            assert ts.observation["reference_action"].tobytes() == ref.tobytes()
            assert bool(ts.observation["success"]) == info["is_success"]
            assert float(ts.observation["pos_err"]) == info["pos_err"]
            if term or trunc:
                assert ts.last()
                assert ts.discount == (0.0 if term else 1.0)
                assert term or steps == 50
                break
            assert ts.mid()
    conn.send(dm_env_rpc_pb2.LeaveWorldRequest())
    conn.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=world))
    conn.close()
    channel.close()


def test_settings_and_actions_are_refused_by_name(live_server):
    channel = grpc.insecure_channel(live_server.address)
    conn = dm_connection.Connection(channel)

    def create(**settings):
        packed = {k: tensor_utils.pack_tensor(v) for k, v in settings.items()}
        return conn.send(dm_env_rpc_pb2.CreateWorldRequest(settings=packed)).world_name

    with pytest.raises(error.DmEnvRpcError, match="settings.task: required"):
        create(seed=1)
    with pytest.raises(error.DmEnvRpcError, match="settings.colour: unknown setting"):
        create(task=TASK, colour="red")
    with pytest.raises(error.DmEnvRpcError, match="settings.seed: must be non-negative"):
        create(task=TASK, seed=-1)
    with pytest.raises(error.DmEnvRpcError, match="reach.pos_tolx"):
        create(task=TASK, config='{"reach": {"pos_tolx": 1}}')
    with pytest.raises(error.DmEnvRpcError, match="Fly-v0"):
        create(task="Fly-v0")
    world = create(task=TASK)
    specs = conn.send(dm_env_rpc_pb2.JoinWorldRequest(world_name=world)).specs
    assert specs.actions[1].name == "action"
    names = {s.name for s in specs.observations.values()}
    assert {"observation", "reward", "discount", "reference_action", "success", "terminated"} <= names
    uid = {s.name: k for k, s in specs.observations.items()}
    r = conn.send(dm_env_rpc_pb2.StepRequest(requested_observations=[uid["observation_names"], uid["action_names"]]))
    local = gym.make(f"quadmanip/{TASK}").unwrapped
    assert list(tensor_utils.unpack_tensor(r.observations[uid["observation_names"]])) == local.obs_names
    assert len(tensor_utils.unpack_tensor(r.observations[uid["action_names"]])) == 6
    # The second connection cannot join the world the first holds, nor destroy it.
    other = dm_connection.Connection(grpc.insecure_channel(live_server.address))
    with pytest.raises(error.DmEnvRpcError, match="already has its one agent"):
        other.send(dm_env_rpc_pb2.JoinWorldRequest(world_name=world))
    with pytest.raises(error.DmEnvRpcError, match="has an agent joined"):
        other.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=world))
    bad = tensor_utils.pack_tensor(np.array([0, 0, 0, 2, 0, 0], np.float32))
    with pytest.raises(error.DmEnvRpcError, match="component 3 is 2"):
        conn.send(dm_env_rpc_pb2.StepRequest(actions={1: bad}))
    # A ResetWorld from the other connection interrupts the running sequence once.
    other.send(dm_env_rpc_pb2.ResetWorldRequest(world_name=world))
    r = conn.send(dm_env_rpc_pb2.StepRequest())
    assert r.state == dm_env_rpc_pb2.EnvironmentStateType.INTERRUPTED
    r = conn.send(dm_env_rpc_pb2.StepRequest())
    assert r.state == dm_env_rpc_pb2.EnvironmentStateType.RUNNING
    conn.send(dm_env_rpc_pb2.LeaveWorldRequest())
    other.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=world))
    other.close()
    conn.close()
    channel.close()
