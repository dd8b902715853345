"""Adding a policy is its module and one registry entry: each entry's flags are its class's, and a policy
registered from outside the package runs from the CLI, is named in its help and checks, and is recorded as its
own kind in the results."""

import dataclasses
import subprocess
import sys
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np
import pytest
import xarray as xr

import bandits.policies as registry
from bandits.policies import POLICIES, PolicyEntry, classic_kinds, make_policy, policy_class, policy_kind, register_policy
from bandits.policies.base import DecisionView, PolicyInfo, traced_hyperparameters, uses_truth


@pytest.mark.parametrize("name", list(POLICIES))
def test_every_entry_carries_its_classs_flags(name):
    entry, cls = POLICIES[name], policy_class(name)
    assert entry.uses_belief == cls.uses_belief
    assert entry.uses_truth == uses_truth(cls)
    assert entry.statistics == ("statistics" in {f.name for f in dataclasses.fields(cls)})
    assert entry.description and "\n" not in entry.description
    assert policy_kind(make_policy(name)) == name
    assert classic_kinds() == ("ucb", "egreedy", "softmax")


@traced_hyperparameters()  # offset is static: it picks a site, it is not a rate
@dataclass(frozen=True)
class RoundRobin:
    """Site (step + offset) mod K: a survey that visits every site in turn."""

    offset: int = 0
    uses_belief = False

    def select(self, key, view: DecisionView):
        n_arms = view.contexts.shape[0]
        arm = (view.step + self.offset) % n_arms
        return arm, PolicyInfo.without_efe(jnp.zeros(n_arms).at[arm].set(1.0))


@pytest.fixture
def round_robin():
    entry = register_policy(
        "round-robin",
        PolicyEntry(
            "every site in turn", RoundRobin, uses_belief=False, knows="nothing but the step: every site in turn", color="tab:cyan"
        ),
    )
    yield entry
    del registry.POLICIES["round-robin"]


def test_a_policy_registered_from_outside_runs_from_the_cli_and_is_its_own_kind(round_robin, tmp_path):
    from evaluation.cli import catalog
    from evaluation.cli.main import build_parser, main

    catalog.check_policy_names("ucb, round-robin")
    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    assert "round-robin (every site in turn)" in " ".join(sub.choices["run"].format_help().split())
    out = tmp_path / "r.nc"
    argv = ["run", "--runs", "2", "--steps", "7", "--policies", "ucb,round-robin", "--instance", "gaussian", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    ds = xr.open_dataset(out)
    assert list(ds["policy_kind"].values) == ["ucb", "round-robin"]
    from evaluation.paper_claims import knowledge
    from evaluation.plots import policy_style

    # the report's table and the figures read the entry, as for a built-in policy
    assert knowledge("round-robin", ds) == "nothing but the step: every site in turn"
    assert policy_style("round-robin", ds) == {"color": "tab:cyan", "ls": "-"}
    choices = ds["choice"].sel(policy="round-robin").values
    n_arms = ds.sizes["arm"]
    np.testing.assert_array_equal(choices, np.tile(np.arange(7) % n_arms, (2, 1)))
    assert make_policy("round-robin", offset=1).offset == 1


def test_a_taken_name_or_a_wrong_entry_is_refused():
    with pytest.raises(ValueError, match="registered already"):
        register_policy("ts", PolicyEntry("another", RoundRobin, uses_belief=False))
    with pytest.raises(ValueError, match="PolicyEntry"):
        register_policy("plain", RoundRobin)
    with pytest.raises(ValueError, match="unknown policy 'nope'; choose from aif, ts"):
        make_policy("nope")


def test_naming_and_checking_policies_imports_no_jax():
    code = (
        "import sys; from evaluation.cli import catalog; import bandits.policies as p; "
        "catalog.check_policy_names('aif,ts'); p.classic_kinds(); print('jax' in sys.modules)"
    )
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"


def test_every_built_in_entry_says_what_it_knows_and_has_a_colour_of_its_own():
    """The report's table and the figures read these; a registered policy without them still plots (the next colour)."""
    from matplotlib.colors import is_color_like

    from evaluation.plots import policy_style

    colors = [entry.color for entry in POLICIES.values()]
    assert all(is_color_like(c) for c in colors) and len(set(colors)) == len(colors)
    assert all(entry.knows and "\n" not in entry.knows for entry in POLICIES.values())
    assert policy_style("ucb") == {"color": "tab:green", "ls": "-"}
