"""Shared pytest configuration: slow validations run only with --runslow."""

import pytest


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False, help="also run the slow physics validations")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow validation: run with --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
