"""The inference settings a zoo model ships with, chosen on ``val_open_tune``.

A zoo model's ``config.yaml`` is its training config with the settings chosen for it on the
tuning split by ``tools/tune_mining.py`` (object-mask threshold; mining mode and K) or, for the K
rule, by ``tools/tradeoff.py`` (``MINING.TOP_K_SCOPE`` and its K), so that
``--eval-only``, ``DefaultPredictor(get_config(NAME))``, ``tools/demo.py``, the regression gate
and ``make demo`` all read the same values from the same file. :func:`settings_from_records`
turns the tuning records into config keys, :func:`write_zoo_config` writes the file with a
header naming each setting's record, and ``train_info.json`` keeps the same in
``inference_settings``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

__all__ = ["SETTING_KEYS", "settings_from_records", "write_zoo_config"]

THRESHOLD = "MODEL.MASK_FORMER.TEST.OBJECT_MASK_THRESHOLD"
MODE = "MODEL.HYP2FORMER.MINING.MODE"
TOP_K = "MODEL.HYP2FORMER.MINING.TOP_K"
SCOPE = "MODEL.HYP2FORMER.MINING.TOP_K_SCOPE"
SETTING_KEYS = (THRESHOLD, MODE, TOP_K, SCOPE)


def settings_from_records(mode: str, threshold_record: str | Path | None = None,
                          top_k_record: str | Path | None = None,
                          scope_record: str | Path | None = None) -> dict[str, dict[str, Any]]:
    """``{config key: {"value", "source"}}`` from ``tools/tune_mining.py`` records.

    ``mode``: the mining mode the model ships with (``hierarchy`` for a model with a hyperbolic
    branch, ``all_remaining`` for the paper's baseline, or ``closed``). A threshold record's
    ``chosen.object_mask_threshold`` and a K record's ``chosen.top_k`` become the settings; a
    scope record (``tools/tradeoff.py``'s ``scope_choice.json``) gives ``chosen.top_k_scope``
    and the K chosen for that scope (instead of a K record). Each record must come from
    ``val_open_tune``.

    Raises:
        ValueError: a record was made on another split, a K or scope record with a mode other
            than ``hierarchy``, or both a K record and a scope record.
    """
    if top_k_record is not None and scope_record is not None:
        raise ValueError("give a K record or a scope record (which has its K), not both")
    out: dict[str, dict[str, Any]] = {MODE: {"value": mode, "source": "the model's open-set mode"}}
    for key, record, field in ((THRESHOLD, threshold_record, "object_mask_threshold"),
                               (TOP_K, top_k_record, "top_k"), (SCOPE, scope_record, "top_k_scope"),
                               (TOP_K, scope_record, "top_k")):
        if record is None:
            continue
        data = json.loads(Path(record).read_text())
        if data.get("dataset") != "shapes_ow_val_open_tune":
            raise ValueError(f"{record}: made on {data.get('dataset')!r}; zoo settings are chosen on "
                             "shapes_ow_val_open_tune only")
        if key in (TOP_K, SCOPE) and mode != "hierarchy":
            raise ValueError(f"{record}: K applies to hierarchy mining, not to mode {mode!r}")
        out[key] = {"value": type(data["chosen"][field])(data["chosen"][field]), "source": str(record)}
    return out


def write_zoo_config(cfg, path: str | Path, name: str, settings: dict[str, dict[str, Any]]) -> Path:
    """Write zoo model ``name``'s config: ``cfg`` (its training config) with ``settings``
    applied, ``MODEL.WEIGHTS: zoo://NAME``, and a header that names each setting's record."""
    cfg = cfg.clone()
    cfg.defrost()
    for key, s in settings.items():
        node = cfg
        *parents, leaf = key.split(".")
        for p in parents:
            node = node[p]
        if leaf not in node:
            raise KeyError(f"{key}: not a config key")
        node[leaf] = s["value"]
    cfg.MODEL.WEIGHTS = f"zoo://{name}"
    header = [f"# Zoo model {name}: its training config, with the inference settings chosen on",
              "# val_open_tune (never on val_open or val_closed):"]
    header += [f"#   {k}: {s['value']!r} ({s['source']})" for k, s in settings.items()]
    path = Path(path)
    path.write_text("\n".join(header) + "\n" + cfg.dump())
    return path
