"""The imitation's one leaf size and shrink for every seed, from all seeds' validation episodes together."""

import pytest

from hopper_experiments.imitation import ImitationConfig, pooled_choice, variant_key


def seed(diffs: dict[tuple[int, float], float]) -> dict:
    return {"validation_diff": {variant_key(*c): v for c, v in diffs.items()}}


def test_the_variant_of_best_mean_over_the_seeds_is_chosen_not_any_one_seed_s_best():
    config = ImitationConfig(leaves=(1, 20), shrinks=(0.5, 1.0))
    choices = [seed({(1, 0.5): 10.0, (1, 1.0): 30.0, (20, 0.5): 0.0, (20, 1.0): 0.0}),  # this seed alone: leaf 1, 1
               seed({(1, 0.5): 12.0, (1, 1.0): -20.0, (20, 0.5): 0.0, (20, 1.0): 0.0})]
    chosen, pooled = pooled_choice(choices, config)
    assert chosen == (1, 0.5)
    assert pooled == pytest.approx({"leaf 1, shrink 0.5": 11.0, "leaf 1, shrink 1": 5.0, "leaf 20, shrink 0.5": 0.0,
                                    "leaf 20, shrink 1": 0.0})


def test_a_tie_goes_to_the_larger_leaf_and_the_smaller_shrink_nearer_the_best_fixed_gains():
    config = ImitationConfig(leaves=(1, 20), shrinks=(0.5, 1.0))
    choices = [seed(dict.fromkeys([(1, 0.5), (1, 1.0), (20, 0.5), (20, 1.0)], 4.0))]
    assert pooled_choice(choices, config)[0] == (20, 0.5)
