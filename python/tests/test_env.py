"""The Gymnasium environment: the checker, the mask, determinism, learnability."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cellc
from conftest import ROOT


@pytest.fixture(scope="module")
def glue():
    return cellc.compile(ROOT / "examples" / "small_glue.cell")


@pytest.fixture(scope="module")
def underbody():
    return cellc.compile(ROOT / "examples" / "underbody.cell")


def test_it_passes_the_gymnasium_checker(glue, underbody):
    for cell in (glue, underbody):
        env = cell.env(on_unsafe="replace")
        check_env(env, skip_render_check=True)
        assert isinstance(env.action_space, gym.spaces.Discrete)
        assert env.action_space.n == len(cell.action_names)
        names = cell.action_names
        assert names[0] == "advance"
        assert sum(n.startswith("home(") for n in names) == len(cell.robots)
        assert sum(n.startswith("recover(") for n in names) == len(cell.robots)


def test_spaces_masks_and_info(glue):
    env = glue.env()
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.int32 and obs.shape == env.observation_space.shape
    assert obs.shape == (4 * len(glue.robots) + len(glue.tasks),)
    assert env.observation_space.contains(obs)
    mask = env.action_masks()
    assert mask.dtype == np.bool_ and mask.shape == (env.action_space.n,) and mask.any()
    assert (info["action_mask"] == mask).all()
    evals = info["evaluations"]
    assert sorted(e["action"] for e in evals) == list(np.flatnonzero(mask))
    for e in evals:
        assert e["lower_bound_s"] >= 0
        assert e["rollout_s"] is None or e["rollout_s"] >= e["lower_bound_s"] - 1e-9
    # An unsafe action raises, names the action, and changes nothing.
    bad = int(np.flatnonzero(~mask)[0])
    with pytest.raises(cellc.UnsafeActionError, match="not allowed by the shield"):
        env.step(bad)
    assert (env.action_masks() == mask).all()
    with pytest.raises(ValueError, match="not an action"):
        env.step(env.action_space.n)
    # Replaced when configured, and counted.
    env = glue.env(on_unsafe="replace")
    env.reset(seed=3)
    best = env.best_allowed()
    obs2, r, term, trunc, info = env.step(bad)
    assert info["replaced"] == 1 and env.replaced == 1
    ref = glue.env()
    ref.reset(seed=3)
    obs3, r3, *_ = ref.step(best)
    assert (obs2 == obs3).all() and r == r3


def test_the_return_is_minus_the_cycle_time_and_seeded_resets_replay(underbody):
    env = underbody.env(evaluations=False)

    def episode(seed=None):
        obs, info = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        ret, steps, obs_seen = 0.0, 0, [obs.copy()]
        while True:
            a = rng.choice(np.flatnonzero(env.action_masks()))
            obs, r, term, trunc, info = env.step(a)
            ret += r
            steps += 1
            obs_seen.append(obs.copy())
            assert r <= 0
            if term or trunc:
                assert term and not trunc
                assert obs[4 * len(underbody.robots):].all(), "every task done"
                assert abs(-ret - info["elapsed_s"]) < 1e-9
                return ret, steps, np.array(obs_seen)

    a = episode(seed=11)
    others = [episode() for _ in range(5)]
    b = episode(seed=11)
    assert a[0] == b[0] and a[1] == b[1] and (a[2] == b[2]).all()
    assert any(o[0] != a[0] for o in others)


def test_a_random_masked_agent_sees_no_violation_in_1000_episodes(underbody):
    env = underbody.env(evaluations=False, monitor=True)
    rng = np.random.default_rng(7)
    env.reset(seed=0)
    episodes = steps = 0
    returns = []
    ret = 0.0
    while episodes < 1000:
        a = rng.choice(np.flatnonzero(env.action_masks()))
        _, r, term, trunc, _ = env.step(a)
        ret += r
        steps += 1
        if term or trunc:
            assert term and not trunc
            episodes += 1
            returns.append(-ret)
            ret = 0.0
            env.reset()
    assert env.violations == 0, env.first_violation
    # The random scheduler's mean cycle time, as `cellc run --scheduler random` finds it.
    ref = underbody.simulate(scheduler="random", cycles=1000, seed=0)
    assert abs(np.mean(returns) - ref["avg_s"]) < 0.1 * ref["avg_s"]


def test_a_tabular_q_learner_gets_within_5_percent_of_greedy(glue):
    """Tabular Q-learning on the observations as given: zero-initialised values
    (optimistic, since every reward is negative) drive the exploration with a decaying
    epsilon; full backups (step size 1), which suit a cell whose only randomness is an
    occasional interruption. Then 400 greedy episodes on other seeds (still learning,
    as an agent in service would) against the greedy controller on the same seeds."""
    env = glue.env(evaluations=False, monitor=False)
    n = env.action_space.n
    rng = np.random.default_rng(1)
    q = {}

    def values(key):
        v = q.get(key)
        if v is None:
            v = q[key] = np.zeros(n)
        return v

    def greedy(v, mask):
        allowed = np.flatnonzero(mask)
        return int(allowed[np.argmax(v[allowed])])

    def episode(eps):
        obs, _ = env.reset()
        mask, key = env.action_masks(), obs.tobytes()
        while True:
            v = values(key)
            explore = rng.random() < eps
            a = int(rng.choice(np.flatnonzero(mask))) if explore else greedy(v, mask)
            obs, r, term, trunc, info = env.step(a)
            mask2, key2 = env.action_masks(), obs.tobytes()
            v[a] = r if term else r + values(key2)[np.flatnonzero(mask2)].max()
            mask, key = mask2, key2
            if term or trunc:
                assert term
                return info["elapsed_s"]

    episodes = 3000
    env.reset(seed=100)
    first = np.mean([episode(1.0) for _ in range(200)])
    for k in range(episodes):
        episode(max(0.0, 1.0 - k / (0.3 * episodes)))
    env.reset(seed=5000)
    learned = np.mean([episode(0.0) for _ in range(400)])

    def controller():
        env.reset()
        while True:
            _, _, term, trunc, info = env.step(env.best_allowed())
            if term or trunc:
                return info["elapsed_s"]

    env.reset(seed=5000)
    greedy_s = np.mean([controller() for _ in range(400)])
    run = glue.simulate(scheduler="greedy", cycles=400, seed=5000)["avg_s"]
    assert abs(greedy_s - run) < 0.03 * run
    assert learned <= 1.05 * greedy_s, (learned, greedy_s)
    assert learned < 0.8 * first, (learned, first)


def test_the_vector_env_equals_single_envs(glue):
    n = 4
    venv = glue.vector_env(n)
    singles = [glue.env(evaluations=False, monitor=False) for _ in range(n)]
    obs, info = venv.reset(seed=20)
    for k, s in enumerate(singles):
        o, _ = s.reset(seed=20 + k)
        assert (obs[k] == o).all()
    assert venv.observation_space.shape == (n, singles[0].observation_space.shape[0])
    rng = np.random.default_rng(2)
    finished = 0
    for _ in range(400):
        masks = venv.action_masks()
        acts = np.array([rng.choice(np.flatnonzero(m)) for m in masks])
        obs, rew, term, trunc, infos = venv.step(acts)
        for k, s in enumerate(singles):
            o, r, t, tr, _ = s.step(acts[k])
            assert r == rew[k] and t == term[k] and tr == trunc[k]
            if t or tr:
                finished += 1
                assert (infos["final_obs"][k] == o).all() and infos["_final_obs"][k]
                o, _ = s.reset()
            assert (obs[k] == o).all()
            assert (masks[k] == masks[k]).all()
    assert finished > 20
    bad = np.array([int(np.flatnonzero(~m)[0]) for m in venv.action_masks()])
    with pytest.raises(cellc.UnsafeActionError, match="environment 0"):
        venv.step(bad)
