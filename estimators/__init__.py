"""Estimators: the plug-in contract, the registry, the conformance kit, shared preintegration and the built-ins."""
