"""Write the app's OpenAPI schema: ``python -m service.api.openapi > openapi/openapi.json``.

The committed ``openapi/openapi.json`` is the contract; a test fails when the app drifts.
"""

from __future__ import annotations

import json

from service.api.app import create_app
from service.api.settings import Settings


def schema() -> dict:
    """The OpenAPI document of the app (no models are loaded to build it)."""
    return create_app(Settings()).openapi()


def main() -> None:
    print(json.dumps(schema(), indent=2, sort_keys=True))


if __name__ == "__main__":
    main()
