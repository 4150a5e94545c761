"""The paper's methods as configurations of one agent (DESIGN.md §5).

| method      | features / SR | encoder trained by | actor         |
| ----------- | ------------- | ------------------ | ------------- |
| srcp        | HILP φ + ψ    | saliency dynamics  | consistency   |
| srcp_fb     | FB            | saliency dynamics  | consistency   |
| srcp_no_se  | HILP φ + ψ    | SR losses          | consistency   |
| srcp_no_cp  | HILP φ + ψ    | saliency dynamics  | DDPG          |
| hilp        | HILP φ + ψ    | SR losses          | DDPG          |
| fb          | FB            | SR (FB) losses     | DDPG          |
"""

from __future__ import annotations

from typing import Any

METHODS: dict[str, dict[str, Any]] = {
    "srcp": {},
    "srcp_fb": {"features": "fb"},
    "srcp_no_se": {"encoder_loss": "sr"},
    "srcp_no_cp": {"actor": "ddpg"},
    "hilp": {"encoder_loss": "sr", "actor": "ddpg"},
    "fb": {"features": "fb", "encoder_loss": "sr", "actor": "ddpg"},
}


def method_kwargs(method: str) -> dict[str, Any]:
    try:
        return dict(METHODS[method])
    except KeyError:
        raise ValueError(f"Unknown method {method!r}; valid methods are {list(METHODS)}.") from None
