"""The 1-D race: the removal rule (eta margin on negative performance), convergence, the cap."""
from typing import Any

import numpy as np
import pytest

from flocking_core.optimize.race import Race, removal_mask
from flocking_core.optimize.tukey import critical_difference


def drive(race: Race, perf, max_blocks: int = 10_000):
    """Run a race against perf(point, iteration) -> y."""
    for _ in range(max_blocks):
        if race.done:
            return race.outcome
        race.tell({(i, j): perf(i, j) for (i, j) in race.ask()})
    raise AssertionError("race did not finish")


def test_removal_rule_is_literal_on_negative_performance():
    # P_max = -10, eta = 0.05: (1 - eta) * P_max = -9.5, i.e. 0.5 above the best mean.
    means = np.array([-10.0, -10.2, -10.6, -12.0])
    mask, m = removal_mask(means, d=1.0, eta=0.05)
    assert m == 0
    # -9.5 - mean > 1.0  <=>  mean < -10.5
    assert mask.tolist() == [False, False, True, True]
    # once D < eta * |P_max| = 0.5 every other point goes, even one equal to the best
    mask, _ = removal_mask(np.array([-10.0, -10.0, -10.0]), d=0.49, eta=0.05)
    assert mask.tolist() == [False, True, True]
    mask, _ = removal_mask(np.array([-10.0, -10.0, -10.0]), d=0.51, eta=0.05)
    assert mask.tolist() == [False, False, False]


def test_eta_margin_makes_removal_harder_on_positive_performance():
    # with y > 0, (1 - eta) * P_max lies below P_max: a margin of eta * P_max is added to D
    mask, _ = removal_mask(np.array([10.0, 9.0, 8.0]), d=0.6, eta=0.05)
    assert mask.tolist() == [False, False, True]


def test_no_test_before_epsilon_and_first_block_batches_epsilon_plus_one():
    race = Race([0.0, 1.0, 2.0], eta=0.05, gamma=0.05, epsilon=10, max_iterations=60)
    first = race.ask()
    assert sorted({j for _, j in first}) == list(range(1, 12))
    assert len(first) == 3 * 11
    race.tell({pi: -1.0 - pi[0] for pi in first[:-1]})
    assert race.iteration == 0 and race.ask() == [first[-1]]  # waits for the whole block


def test_lookahead_speculates_only_after_the_first_test():
    race = Race([0.0, 1.0, 2.0], eta=0.01, gamma=0.05, epsilon=10, max_iterations=60, lookahead=8)
    first = race.ask()
    assert sorted({j for _, j in first}) == list(range(1, 12))  # no speculation before the first test
    rng = np.random.default_rng(3)
    race.tell({pi: -3.0 + rng.normal() for pi in first})  # equal means: the first test ends nothing
    assert race.iteration == 11 and not race.done
    assert sorted({j for _, j in race.ask()}) == list(range(12, 20))  # then lookahead iterations at once


def test_race_with_one_clearly_best_point_converges_to_it():
    rng = np.random.default_rng(1)
    true = [-5.0, -4.0, -2.0, -4.5, -6.0]  # point 2 is best
    noise: dict[tuple[int, int], float] = {}

    def perf(i, j):
        return noise.setdefault((i, j), true[i] + 0.5 * rng.standard_normal())

    race = Race([0.1, 0.2, 0.3, 0.4, 0.5], eta=0.05, gamma=0.05, epsilon=10, max_iterations=60)
    out = drive(race, perf)
    assert out.chosen_index == 2 and out.chosen_value == 0.3
    assert not out.cap_hit
    assert out.iterations == 11  # separated at the first test
    assert out.trials == 5 * 11
    assert set(out.eliminated_at) == {0, 1, 3, 4}


def test_race_stops_by_the_eta_margin_when_d_falls_below_it():
    # two equal points, tiny noise: D shrinks below eta * |P_max| and both but one are removed
    rng = np.random.default_rng(2)
    race = Race([1.0, 2.0], eta=0.05, gamma=0.05, epsilon=3, max_iterations=60)
    out = drive(race, lambda i, j: -10.0 + 0.01 * rng.standard_normal())
    assert not out.cap_hit and out.iterations == 4
    assert len(out.final_active) == 1


def test_a_tie_hits_the_cap_and_reports_it():
    rng = np.random.default_rng(3)
    race = Race([1.0, 2.0, 3.0], eta=0.05, gamma=0.05, epsilon=5, max_iterations=25)
    # equal means, noise far above eta * |P_max| = 0.05
    out = drive(race, lambda i, j: -1.0 + 1.0 * rng.standard_normal())
    assert out.cap_hit
    assert out.iterations == 25
    means = out.means
    best = max(out.final_active, key=lambda i: means[i])
    assert out.chosen_index == best


def test_decisions_use_the_tukey_critical_difference():
    # replay a race by hand and compare the active set after the first test
    rng = np.random.default_rng(4)
    table = rng.normal(loc=[[-3.0], [-3.2], [-4.0], [-3.1]], scale=0.6, size=(4, 60))
    race = Race([0, 1, 2, 3], eta=0.05, gamma=0.05, epsilon=4, max_iterations=60)
    race.tell({(i, j): table[i, j - 1] for (i, j) in race.ask()})
    means = table[:, :5].mean(axis=1)
    d = critical_difference(table[:, :5], 0.05)
    keep = [i for i in range(4) if not ((0.95 * means.max() - means[i] > d) and i != means.argmax())]
    assert race.active == keep


@pytest.mark.parametrize("lookahead", [2, 5, 17])
def test_lookahead_changes_batches_not_the_outcome(lookahead):
    rng = np.random.default_rng(5)
    table = rng.normal(loc=np.array([-3.0, -2.9, -3.5, -2.95, -4.0])[:, None], scale=0.8, size=(5, 40))
    outs = []
    for la in (1, lookahead):
        race = Race(list(range(5)), eta=0.05, gamma=0.05, epsilon=5, max_iterations=40, lookahead=la)
        outs.append(drive(race, lambda i, j: table[i, j - 1]))
    a, b = outs
    assert (a.chosen_index, a.iterations, a.trials, a.cap_hit, a.eliminated_at) == \
           (b.chosen_index, b.iterations, b.trials, b.cap_hit, b.eliminated_at)
    assert b.told >= b.trials and a.told == a.trials


def test_single_point_needs_no_trial_and_bad_settings_raise():
    race = Race([0.5], eta=0.05, gamma=0.05, epsilon=10, max_iterations=60)
    assert race.done and race.ask() == [] and race.outcome is not None
    assert race.outcome.chosen_value == 0.5 and race.outcome.trials == 0
    for kw in ({"eta": 0.0}, {"eta": 1.0}, {"gamma": 1.5}, {"epsilon": 1}, {"max_iterations": 5}):
        args: dict[str, Any] = {"eta": 0.05, "gamma": 0.05, "epsilon": 10, "max_iterations": 60, **kw}
        with pytest.raises(ValueError):
            Race([1, 2], **args)
    race = Race([1, 2], eta=0.05, gamma=0.05, epsilon=2, max_iterations=10)
    with pytest.raises(KeyError):
        race.tell({(5, 1): -1.0})
