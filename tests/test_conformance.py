"""The conformance kit applied to every built-in estimator."""

from estimators import registry
from estimators.checks import parametrize_with_checks

BUILTINS = [registry.make(n) for n in registry.names() if n in registry.BUILTINS]


@parametrize_with_checks(BUILTINS)
def test_builtin_conforms(estimator, check):
    check(estimator)
