"""The published numbers, for side-by-side tables (docs/conventions.md, "The paper's numbers").

Source: Kundu et al., *DexAvatar: 3D Sign Language Reconstruction with Hand and Body Pose
Priors*, WACV 2026 - Table 1 (comparison with prior methods), Table 2 (body-prior ablation),
Table 3 (hand-prior ablation) and Supplementary Table S3 (hand-prior ablation with a VPoser body
prior). All values are TR-V2V in mm on the SGNify evaluation set (57 signs, 2,872 central frames).

These are the paper's numbers, never the kit's: :func:`with_paper_rows` puts the kit's rows beside
them with a ``source`` column so the two cannot be confused.
"""
from __future__ import annotations

import pandas as pd

__all__ = ["PAPER_SOURCE", "PAPER_TABLES", "paper_table", "with_paper_rows"]

PAPER_SOURCE = "Kundu et al., WACV 2026"

PAPER_TABLES: dict[str, dict] = {
    "table1": {
        "caption": "Table 1: TR-V2V (mm) against prior methods",
        "columns": ["UBody(-F)", "LHand", "RHand"],
        "rows": {
            "FrankMoCap": [78.07, 20.47, 19.62],
            "PIXIE": [60.11, 25.02, 22.42],
            "PyMAF-X": [68.61, 21.46, 19.19],
            "SMPLify-SL": [56.07, 22.23, 18.83],
            "SGNify": [55.63, 19.22, 17.50],
            "OSX": [47.32, 18.34, 18.12],
            "Neural Sign Actors": [46.42, 16.17, 15.23],
            "EVA*": [40.38, 13.73, 13.68],
            "DexAvatar": [30.13, 13.53, 13.08],
        },
    },
    "table2": {
        "caption": "Table 2: body-prior ablation, TR-V2V (mm)",
        "columns": ["FBody", "UBody", "UBody(-H)", "UBody(-F)"],
        "rows": {
            "BP_u": [43.18, 29.95, 44.72, 34.06],
            "BP_f": [42.32, 26.78, 41.35, 30.28],
            "BP_f+bio": [42.38, 26.93, 41.88, 30.44],
        },
    },
    "table3": {
        "caption": "Table 3: hand-prior ablation, TR-V2V (mm)",
        "columns": ["UBody(-F)", "LHand", "RHand"],
        "rows": {
            "HP_u": [31.34, 14.19, 13.92],
            "HP_f": [30.17, 13.55, 13.06],
            "HP_f+bio": [30.13, 13.53, 13.08],
        },
    },
    "tableS3": {
        "caption": "Supp. Table S3: hand-prior ablation with the VPoser body prior, TR-V2V (mm)",
        "columns": ["UBody(-F)", "LHand", "RHand"],
        "rows": {
            "HP_u": [37.25, 13.56, 14.53],
            "HP_f": [36.79, 13.39, 14.06],
            "HP_f+bio": [36.77, 13.37, 13.82],
        },
    },
}


def paper_table(name: str) -> pd.DataFrame:
    """One paper table as a DataFrame: index ``method``, the table's region columns (mm)."""
    if name not in PAPER_TABLES:
        raise KeyError(f"unknown paper table {name!r}; have {sorted(PAPER_TABLES)}")
    t = PAPER_TABLES[name]
    df = pd.DataFrame.from_dict(t["rows"], orient="index", columns=t["columns"]).astype(float)
    df.index.name = "method"
    return df


def with_paper_rows(kit: pd.DataFrame, name: str, label: str = "kit (embedded synthetic data)") -> pd.DataFrame:
    """The paper's rows, then the kit's rows, with a first column ``source`` (``"paper"`` /
    ``label``). ``kit``: index = method name, columns including the table's regions (others are
    dropped; a missing region column is NaN). Index ``method`` (a method may appear twice, once
    per source)."""
    paper = paper_table(name)
    cols = list(paper.columns)
    if not set(cols) & set(map(str, kit.columns)):
        raise ValueError(f"kit table has none of {name}'s columns {cols} (has {list(kit.columns)})")
    if label == "paper":
        raise ValueError("label 'paper' is reserved for the published numbers")
    mine = kit.reindex(columns=cols).astype(float)
    mine.index = mine.index.map(str)
    mine.index.name = "method"
    paper.insert(0, "source", "paper")
    mine.insert(0, "source", label)
    return pd.concat([paper, mine])
