"""Adding an EFE approximation is its module and one registry entry: each entry's declared options are its
factory's, and one registered here from outside the package is seen by the CLI's checks and help, the aif
policy and the EFE, without importing JAX to name it."""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import inference.outcome_integrals as registry
from bandits.efe import expected_free_energy
from bandits.policies import ActiveInference
from inference.belief import GaussianBelief
from inference.outcome_integrals import APPROXIMATIONS, ApproximationEntry, factory_options, get_integrals, register_approximation
from inference.outcome_integrals.unscented import unscented


@pytest.mark.parametrize("name", list(APPROXIMATIONS))
def test_every_entry_declares_its_factorys_options_and_describes_itself(name):
    entry = APPROXIMATIONS[name]
    assert entry.options == factory_options(name)
    assert entry.description and "\n" not in entry.description
    assert get_integrals(name).name == name


def wide_sigma_points(spread: float = 2.0):
    """The unscented rule with kappa = spread: an outside approximation for the test below."""
    return unscented(kappa=spread)._replace(name="wide-sigma")


@pytest.fixture
def registered():
    entry = register_approximation("wide-sigma", ApproximationEntry("unscented with wider sigma points", wide_sigma_points, ("spread",)))
    yield entry
    del registry.APPROXIMATIONS["wide-sigma"]


def test_an_approximation_registered_from_outside_is_used_everywhere(registered):
    from evaluation.cli import catalog

    catalog.check_approximation_name("wide-sigma")
    assert "wide-sigma: unscented with wider sigma points" in " ".join(_run_help().split())  # the help, unwrapped
    with pytest.raises(ValueError, match="unknown option"):
        get_integrals("wide-sigma", kappa=1.0)
    # the EFE under the new name is the unscented rule's at kappa = spread, computed independently
    rng = np.random.default_rng(3)
    factor = rng.normal(0.0, 0.3, (9, 9))
    belief = GaussianBelief(jnp.asarray(rng.normal(0.0, 1.0, 9)), jnp.asarray(factor @ factor.T + 0.2 * np.eye(9)))
    context, preference = jnp.asarray([0.3, -1.0]), np.asarray([0.6, 0.3, 0.1])
    ours = expected_free_energy(belief, context, preference, method="wide-sigma", key=jax.random.PRNGKey(0))
    theirs = get_integrals("unscented", kappa=2.0)
    direct = expected_free_energy(belief, context, preference, method="unscented", key=jax.random.PRNGKey(0))
    assert theirs != get_integrals("wide-sigma")
    assert float(ours.G) != pytest.approx(float(direct.G), rel=1e-6)  # kappa 2 is not unscented's default kappa 1
    kappa2 = expected_free_energy(belief, context, preference, method="unscented", key=jax.random.PRNGKey(0), kappa=2.0)
    np.testing.assert_allclose(ours.G, kappa2.G, rtol=1e-12)
    assert ActiveInference(method="wide-sigma").integrals.name == "wide-sigma"


def _run_help() -> str:
    from evaluation.cli.main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return sub.choices["run"].format_help()


def test_a_taken_name_or_a_wrong_entry_is_refused():
    with pytest.raises(ValueError, match="registered already"):
        register_approximation("mc", ApproximationEntry("another", wide_sigma_points))
    with pytest.raises(ValueError, match="ApproximationEntry"):
        register_approximation("plain", wide_sigma_points)
    assert "plain" not in APPROXIMATIONS


def test_naming_and_checking_approximations_imports_no_jax():
    code = (
        "import sys; import inference.outcome_integrals as r; from evaluation.cli import catalog; "
        "catalog.check_approximation_name('probit'); r.approximation_options('mc'); print('jax' in sys.modules)"
    )
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"
