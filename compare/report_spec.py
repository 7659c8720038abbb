"""Report specs: ``reports/NAME.toml`` parsed and checked (compare.report has the format).

A spec names its renderer (``[report] kind``), its campaigns (``[campaigns.ID]``, the compare.campaign
schema as sub-tables, with ``quick`` and ``test`` overrides) and the renderer's options.
"""

from __future__ import annotations

import copy
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

SIZES = ("full", "quick", "test")
_SPEC_TOP = ("report", "options", "estimator", "campaigns")
_REPORT_KEYS = ("kind", "title", "description", "changes")
_CAMPAIGN_TABLES = ("campaign", "scenario", "grid", "estimator")
_OVERRIDE_KEYS = ("campaign", "scenario", "grid", "estimators")


class ReportError(ValueError):
    """An invalid report spec or request; one line naming the file and key."""


# ---------------------------------------------------------------------------------------------------
# spec
@dataclass
class ReportSpec:
    name: str
    kind: str
    title: str
    description: str
    changes: str
    options: dict
    campaigns: dict  # id → campaign mapping (full size)
    overrides: dict  # id → {"quick": {...}, "test": {...}}
    source: str
    path: Path | None = None

    def campaign_mapping(self, cid: str, size: str = "full") -> dict:
        if cid not in self.campaigns:
            raise ReportError(f"{self.source}: campaigns.{cid}: no such campaign (known: {', '.join(self.campaigns)})")
        m = copy.deepcopy(self.campaigns[cid])
        layers = {"full": [], "quick": ["quick"], "test": ["quick", "test"]}[size]
        for layer in layers:
            ov = self.overrides.get(cid, {}).get(layer)
            if not ov:
                continue
            for t in ("campaign", "scenario", "grid"):
                if t in ov:
                    m.setdefault(t, {}).update(copy.deepcopy(ov[t]))
            if "estimators" in ov:
                keep = list(ov["estimators"])
                labels = [e.get("label", e.get("name")) for e in m["estimator"]]
                unknown = [k for k in keep if k not in labels]
                if unknown:
                    raise ReportError(f"{self.source}: campaigns.{cid}.{layer}.estimators: unknown label(s) {unknown} (known: {labels})")
                m["estimator"] = [e for e, lab in zip(m["estimator"], labels) if lab in keep]
        if size != "full":
            c = m.setdefault("campaign", {})
            c["name"] = f"{c.get('name', f'{self.name}-{cid}')}-{size}"
        return m

    def campaign(self, cid: str, size: str = "full"):
        from .campaign import Campaign, CampaignError

        try:
            return Campaign.from_mapping(self.campaign_mapping(cid, size), where=f"{self.source}: campaigns.{cid}", default_name=f"{self.name}-{cid}")
        except CampaignError as e:
            raise ReportError(str(e)) from None


def spec_path(name) -> Path:
    p = Path(name)
    if p.suffix == ".toml" or "/" in str(name):
        if not p.is_file():
            raise ReportError(f"{p}: report spec not found")
        return p
    from .specs import find, looked_in

    s = find(str(name))
    if s is None:
        raise ReportError(f"{name}: no such report (looked for {looked_in(str(name))}; `northbench list reports` lists them)")
    return s.path


def load_spec(name) -> ReportSpec:
    p = spec_path(name)
    where = p.name
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise ReportError(f"{where}: not valid TOML ({e})") from None
    if "report" not in data and "campaign" in data:
        raise ReportError(f"{where}: a campaign, not a report: run it with 'northbench run {p.stem}'")
    for k in data:
        if k not in _SPEC_TOP:
            raise ReportError(f"{where}: {k}: unknown table (known: {', '.join(_SPEC_TOP)})")
    rep = data.get("report", {})
    for k in rep:
        if k not in _REPORT_KEYS:
            raise ReportError(f"{where}: report.{k}: unknown key (known: {', '.join(_REPORT_KEYS)})")
    kind = rep.get("kind", p.stem)
    if not isinstance(kind, str) or not re.match(r"^[a-z][a-z0-9_]*$", kind):
        raise ReportError(f"{where}: report.kind: expected a renderer name, got {kind!r}")
    shared = data.get("estimator")
    camps = data.get("campaigns")
    if not isinstance(camps, dict) or not camps:
        raise ReportError(f"{where}: campaigns: expected at least one [campaigns.ID] table")
    campaigns, overrides = {}, {}
    for cid, c in camps.items():
        if not isinstance(c, dict):
            raise ReportError(f"{where}: campaigns.{cid}: expected a table")
        for k in c:
            if k not in _CAMPAIGN_TABLES + ("quick", "test"):
                raise ReportError(f"{where}: campaigns.{cid}.{k}: unknown key (known: {', '.join(_CAMPAIGN_TABLES + ('quick', 'test'))})")
        m = {k: copy.deepcopy(c[k]) for k in _CAMPAIGN_TABLES if k in c}
        if "estimator" not in m:
            if not shared:
                raise ReportError(f"{where}: campaigns.{cid}: no [[estimator]] tables (and no report-level [[estimator]] list)")
            m["estimator"] = copy.deepcopy(shared)
        m.setdefault("campaign", {}).setdefault("name", f"{p.stem}-{cid}")
        campaigns[cid] = m
        ov = {}
        for layer in ("quick", "test"):
            if layer in c:
                if not isinstance(c[layer], dict):
                    raise ReportError(f"{where}: campaigns.{cid}.{layer}: expected a table")
                for k in c[layer]:
                    if k not in _OVERRIDE_KEYS:
                        raise ReportError(f"{where}: campaigns.{cid}.{layer}.{k}: unknown key (known: {', '.join(_OVERRIDE_KEYS)})")
                ov[layer] = c[layer]
        overrides[cid] = ov
    spec = ReportSpec(
        name=p.stem,
        kind=kind,
        title=str(rep.get("title", p.stem)),
        description=str(rep.get("description", "")),
        changes=str(rep.get("changes", "")),
        options=dict(data.get("options", {})),
        campaigns=campaigns,
        overrides=overrides,
        source=where,
        path=p.resolve(),
    )
    for cid in campaigns:  # validate every size now: no work starts on a bad spec
        for size in SIZES:
            spec.campaign(cid, size)
    return spec


