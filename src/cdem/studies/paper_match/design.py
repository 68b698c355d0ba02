"""The paper-match study's design (docs/paper_match/preregistration.md §1, §4, Amendment 1): its config, the candidates and the stages."""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from pathlib import Path

from cdem.config import choices
from cdem.paper import PAPER_DURATION

from ..ensemble import EnsembleInputError, read_yaml, study_velocities_of

# ---------------------------------------------------------------------------
# Config and candidates (§1, Amendment 1)
# ---------------------------------------------------------------------------
#: the vocabularies are the schema's enums (the study's frozen design used the damping
#: forms local and local_relative; `deformation` came after it, 2026-12-24, and so did the
#: `nonlocal` measure and the `filtered` memory, 2026-12-25)
RATE_MEASURES = choices("numerics", "strain_rate_measure")
RATE_MEMORIES = choices("numerics", "strain_rate_memory")
DAMPING_FORMS = choices("numerics", "damping")
FRAGMENT_RULES = choices("numerics", "fragment_rule")
FRAGMENT_RULE_LABELS = {"any_spring_intact": "all3", "two_of_three_broken": "2of3"}
#: The refinement check of Amendment 2.3: the same candidates at 2.6k, 11.4k and 79.9k
#: target tets, calibration velocities only.
REFINEMENT_STAGES = ("ref2k", "ref11k", "ref80k")
STAGES = ("s1a", "s1b", *REFINEMENT_STAGES, "s2")
#: S2 runs one mesh per ensemble member: its runs are in the member stages s2m0, s2m1, ...
#: (mesh.s2 plus the member's keys), its table is over the members (``s2``).
S2_MEMBER_PREFIX = "s2m"
#: Regular expressions of the stage names: every stage with runs (the workflow's {stage}
#: wildcard) and those whose table is a stage table (S2's own table is over its members).
STAGE_PATTERN = "|".join([*(s for s in STAGES if s != "s2"), f"{S2_MEMBER_PREFIX}[0-9]+"])
#: S2 selects its winner (§4: "the S2 ranking alone decides").
S2_WINNER = 1
#: The stage whose table chooses each stage's candidates (S1b: the best of S1a, §4 and
#: Amendment 1.1; the refinement check: the best admissible of each measure x memory pair
#: of S1a, Amendment 2.3), and the config key of how many a stage's table selects (none
#: for the coarser refinement meshes: S2's candidates come from the finest one).
PREVIOUS_STAGE = {"s1b": "s1a", **{s: "s1a" for s in REFINEMENT_STAGES}, "s2": "ref80k"}
TOP_KEYS = {"s1a": "top_s1a", "s1b": "top_s1b", "ref80k": "top_s2"}
REFINEMENT_VELOCITIES = (25.0, 50.0, 100.0)

#: The default model when the study was registered (the bold levels of §1), which the
#: candidates' distance from it counts against; not today's default (config/config.yaml).
DEFAULT_AT_REGISTRATION = dict(
    strain_rate_measure="spring",
    strain_rate_memory="current",
    damping="local",
    local_damping=0.05,
    fragment_rule="any_spring_intact",
)

#: The config keys a candidate sets (A5: nothing else may differ from today's config).
FACTOR_KEYS = (
    ("numerics", "strain_rate_measure"),
    ("numerics", "strain_rate_memory"),
    ("numerics", "damping"),
    ("numerics", "local_damping"),
    ("numerics", "fragment_rule"),
)
#: Keys a stage itself sets (its mesh and time integration, the velocity of each run): not
#: factors, not A5 differences (Amendment 2.2: S1b and S2 run the numerics the accuracy
#: check adopts; S1a's rescoring pins the numerics S1a ran with).
STAGE_KEYS = (
    ("mesh", "element_size"),
    ("mesh", "target_tets"),
    ("mesh", "seed"),
    ("mesh", "gmsh_seed"),
    ("mesh", "algorithm"),
    ("mesh", "optimize"),
    ("numerics", "time_step_method"),
    ("numerics", "time_step_factor"),
    ("numerics", "mass_scaling_dt"),
    ("numerics", "mass_scaling_ratio"),
    ("scene", "velocities"),
)


#: The settings of gate A4 (:func:`cdem.studies.paper_match.gates.galilean_gate`) where
#: ``gate:`` in the study config leaves them out.
GATE_DEFAULTS = dict(
    velocity=25.0,
    contact_time=20.0e-6,
    end_time=PAPER_DURATION,
    boost=100.0,
    velocity_tolerance=1.0,
    damping_energy_tolerance=0.01,
)


def damping_label(damping, local_damping):
    """Readable name of a damping level: ``cd0`` (c_d = 0, both forms the same model,
    Amendment 1.4), ``cl0.05`` (classical Cundall), ``rel0.02`` (Galilean-invariant),
    ``def0.05`` (deformation only, momentum-conserving)."""
    if float(local_damping) == 0.0:
        return "cd0"
    prefix = {"local": "cl", "local_relative": "rel", "deformation": "def"}[damping]
    return f"{prefix}{float(local_damping):g}"


@dataclass(frozen=True)
class DampingLevel:
    damping: str
    local_damping: float

    @property
    def name(self):
        return damping_label(self.damping, self.local_damping)


@dataclass(frozen=True)
class Candidate:
    strain_rate_measure: str
    strain_rate_memory: str
    damping: str
    local_damping: float
    fragment_rule: str

    @property
    def damping_level(self):
        return damping_label(self.damping, self.local_damping)

    @property
    def dynamic(self):
        """Name of the run setting (everything but the post-processing fragment rule)."""
        return f"{self.strain_rate_measure}-{self.strain_rate_memory}-{self.damping_level}"

    @property
    def name(self):
        return f"{self.dynamic}-{FRAGMENT_RULE_LABELS[self.fragment_rule]}"

    def factors(self):
        return dict(
            strain_rate_measure=self.strain_rate_measure,
            strain_rate_memory=self.strain_rate_memory,
            damping=self.damping,
            local_damping=self.local_damping,
            fragment_rule=self.fragment_rule,
        )

    def run_sets(self):
        """``section.key=value`` overrides of the run (the fragment rule is left out)."""
        return [
            f"numerics.strain_rate_measure={self.strain_rate_measure}",
            f"numerics.strain_rate_memory={self.strain_rate_memory}",
            f"numerics.damping={self.damping}",
            f"numerics.local_damping={float(self.local_damping)!r}",
        ]

    def factors_changed(self):
        """How many of the four factors of §1 differ from today's model (the last tie-break)."""
        today_level = damping_label(DEFAULT_AT_REGISTRATION["damping"], DEFAULT_AT_REGISTRATION["local_damping"])
        return (
            int(self.strain_rate_measure != DEFAULT_AT_REGISTRATION["strain_rate_measure"])
            + int(self.strain_rate_memory != DEFAULT_AT_REGISTRATION["strain_rate_memory"])
            + int(self.damping_level != today_level)
            + int(self.fragment_rule != DEFAULT_AT_REGISTRATION["fragment_rule"])
        )

    @property
    def is_today(self):
        return self.factors_changed() == 0


def _levels(path, factors, key, allowed):
    values = factors.get(key)
    if not isinstance(values, list) or not values or any(v not in allowed for v in values):
        raise EnsembleInputError(f"{path}: factors.{key} = {values!r}: must be a non-empty list of {list(allowed)}")
    if len(set(values)) != len(values):
        raise EnsembleInputError(f"{path}: factors.{key}: levels repeat")
    return list(values)


def _calibration_subset(path, key, data, default, velocities):
    """``data[key]`` (or ``default``) as floats: velocities of the study that include the
    calibration targets' 25, 50 and 100 m/s, else an error naming the key."""
    given = data.get(key, default)
    if (
        not isinstance(given, list)
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in given)
        or not all(any(abs(float(v) - w) < 1e-9 for w in velocities) for v in given)
        or not all(any(abs(float(v) - v0) < 1e-9 for v in given) for v0 in (25.0, 50.0, 100.0))
    ):
        raise EnsembleInputError(
            f"{path}: {key} = {given!r}: must be velocities of the study and include 25, 50 and 100 m/s (targets C1-C6)"
        )
    return [float(v) for v in given]


def load_paper_match_config(path, study_velocities=None):
    """Read config/paper_match.yaml, checked against ``paper_match.schema.json`` (types,
    ranges, unknown keys) and here for what a schema cannot say (the calibration
    velocities, the stages' meshes, the members); returns a dict with ``stage``, ``top_s1a``,
    ``threads_per_run``, ``velocities``, ``mesh`` ({stage: [--set overrides]}),
    ``factors`` (lists of levels; ``damping`` as :class:`DampingLevel`), ``gate``."""
    from ..common import validate_study_config
    from ..ensemble import check_sets

    data = read_yaml(path)
    validate_study_config(data, "paper_match.schema.json", path, EnsembleInputError)  # types and ranges
    stage = data.get("stage", "s1a")
    tops = {key: data.get(key, default) for key, default in (("top_s1a", 8), ("top_s1b", 3), ("top_s2", 3))}
    threads = data.get("threads_per_run", 1)
    velocities = [float(v) for v in data["velocities"]]
    if study_velocities is not None:
        study_velocities_of(path, velocities, study_velocities, "the runs reuse the study's per-velocity config")
    for v in (25.0, 50.0, 100.0):  # the calibration targets need them
        if not any(abs(v - w) < 1e-9 for w in velocities):
            raise EnsembleInputError(f"{path}: velocities must include {v:g} m/s (targets C1-C6)")
    refinement = _calibration_subset(path, "refinement_velocities", data, list(REFINEMENT_VELOCITIES), velocities)
    mesh = data.get("mesh") or {}
    if not isinstance(mesh, dict) or "s1a" not in mesh or stage not in mesh:
        raise EnsembleInputError(
            f"{path}: mesh must map each stage (s1a, whose mesh the gates run on, and {stage}) to its settings"
        )
    unknown_stages = set(mesh) - set(STAGES)
    if unknown_stages:
        raise EnsembleInputError(f"{path}: mesh: unknown stages {sorted(unknown_stages)} (stages: {list(STAGES)})")
    mesh = {name: check_sets(path, f"mesh.{name}", sets) for name, sets in mesh.items()}
    members = data.get("s2_members") or []
    if isinstance(members, str):  # a file of members (config/paper_match_s2_meshes.yaml: `members:`)
        member_file = Path(path).parent.parent / members if not Path(members).is_absolute() else Path(members)
        if not member_file.is_file():
            raise EnsembleInputError(f"{path}: s2_members = {members!r}: no such file ({member_file})")
        content = read_yaml(member_file) or {}
        unknown = set(content) - {"members", "target_tets"}
        if unknown:
            raise EnsembleInputError(f"{member_file}: unknown keys {sorted(unknown)} (members, target_tets)")
        members = content.get("members")
        if "target_tets" in content and isinstance(members, list):  # the file's size, unless a member sets one
            members = [{"mesh.target_tets": content["target_tets"], **(m or {})} for m in members]
    if not isinstance(members, list) or ("s2" in mesh and len(members) < 2):
        raise EnsembleInputError(f"{path}: s2_members must list the mesh keys of at least two S2 members")
    members = [check_sets(path, f"s2_members[{k}]", m) for k, m in enumerate(members)]
    min_members = data.get("s2_min_members", 3)
    if (
        not isinstance(min_members, int)
        or isinstance(min_members, bool)
        or min_members < 1
        or (members and min_members > len(members))
    ):
        raise EnsembleInputError(
            f"{path}: s2_min_members = {min_members!r}: must be an integer in [1, number of S2 members]"
        )
    reuse = {key: data.get(key) or [] for key in ("s2_reuse", "s1b_reuse")}
    for key, sources in reuse.items():
        if not isinstance(sources, list) or not all(r in REFINEMENT_STAGES for r in sources):
            raise EnsembleInputError(
                f"{path}: {key} = {sources!r}: must list refinement stages ({', '.join(REFINEMENT_STAGES)}) whose "
                f"kept records a run of {'an S2 member' if key == 's2_reuse' else 'S1b'} may stand on when it is "
                "the same run"
            )
    s2_velocities = _calibration_subset(path, "s2_velocities", data, velocities, velocities)
    reference = data.get("s2_reference_members", list(range(len(members))))
    if (
        not isinstance(reference, list)
        or not all(isinstance(k, int) and not isinstance(k, bool) and 0 <= k < len(members) for k in reference)
        or len(set(reference)) != len(reference)
        or (members and not reference)
    ):
        raise EnsembleInputError(
            f"{path}: s2_reference_members = {reference!r}: must list distinct indices (from 0) of S2 members, "
            "at least one"
        )
    factors = data["factors"]
    out_factors = {
        "strain_rate_measure": _levels(path, factors, "strain_rate_measure", RATE_MEASURES),
        "strain_rate_memory": _levels(path, factors, "strain_rate_memory", RATE_MEMORIES),
        "fragment_rule": _levels(path, factors, "fragment_rule", FRAGMENT_RULES),
    }
    levels = []
    for item in factors["damping"]:
        if item["damping"] not in DAMPING_FORMS:
            raise EnsembleInputError(
                f"{path}: factors.damping entry {item!r}: damping must be one of {', '.join(DAMPING_FORMS)}"
            )
        levels.append(DampingLevel(item["damping"], float(item["local_damping"])))
    names = [lv.name for lv in levels]
    if len(set(names)) != len(names):
        raise EnsembleInputError(f"{path}: factors.damping: levels repeat ({names}; c_d = 0 is one level)")
    out_factors["damping"] = levels
    gate = dict(GATE_DEFAULTS)
    gate.update({key: float(value) for key, value in (data.get("gate") or {}).items()})
    if gate["end_time"] <= gate["contact_time"]:
        raise EnsembleInputError(f"{path}: gate.end_time must be > gate.contact_time")
    return dict(
        stage=stage,
        **tops,
        threads_per_run=threads,
        velocities=velocities,
        refinement_velocities=refinement,
        mesh=mesh,
        s2_members=members,
        s2_min_members=min_members,
        s2_reuse=list(reuse["s2_reuse"]),
        s1b_reuse=list(reuse["s1b_reuse"]),
        s2_velocities=[v for v in velocities if any(abs(w - v) < 1e-9 for w in s2_velocities)],
        s2_reference_members=sorted(reference),
        factors=out_factors,
        gate=gate,
    )


def today_candidate(factors):
    """Today's model as a candidate (run in S1b and S2 as the reference whatever its gates say, §4)."""
    return next(c for c in candidates(factors) if c.is_today)


def member_stages(study):
    """The stages of S2's members (s2m0, s2m1, ...): one mesh each."""
    return [f"{S2_MEMBER_PREFIX}{k}" for k in range(len(study.get("s2_members") or []))]


def base_stage(stage):
    """``s2`` for a member stage s2m<k>, else the stage itself."""
    return "s2" if stage.startswith(S2_MEMBER_PREFIX) else stage


def stage_sets(study, stage):
    """The ``section.key=value`` overrides of a stage's mesh and runs (a member of S2:
    mesh.s2, then the member's own keys)."""
    if stage.startswith(S2_MEMBER_PREFIX):
        k = int(stage[len(S2_MEMBER_PREFIX) :])
        return list(study["mesh"]["s2"]) + list(study["s2_members"][k])
    return list(study["mesh"][stage])


def reuse_sources(study, stage):
    """The refinement stages whose kept records a run of ``stage`` may stand on when it is
    the same run: ``s2_reuse`` for an S2 member, ``s1b_reuse`` for S1b, else none."""
    if stage.startswith(S2_MEMBER_PREFIX):
        return list(study.get("s2_reuse", []))
    if stage == "s1b":
        return list(study.get("s1b_reuse", []))
    return []


def reuse_sets(study, source, stage, today_cfg):
    """The ``section.key=value`` settings a kept record of ``source`` must meet to stand for
    a run of ``stage``: the stage's own, and every key that ``source`` sets and ``stage``
    does not at its value in today's resolved config (``today_cfg``), which the run of
    ``stage`` takes.  Without the second part a record made with, say, another
    ``mesh.gmsh_seed`` would pass for a stage that leaves that key at its default."""
    from cdem.post.summary import _flatten

    today_flat = _flatten(today_cfg)
    own = stage_sets(study, stage)
    keys = {item.partition("=")[0] for item in own}
    extra = []
    for item in stage_sets(study, source):
        key = item.partition("=")[0]
        if key not in keys:
            if key not in today_flat:
                raise EnsembleInputError(f"{key}: set by stage {source}, but not a key of today's config")
            extra.append(f"{key}={json.dumps(today_flat[key])}")
            keys.add(key)
    return own + extra


def stage_velocities(study, stage):
    """The impact velocities a stage scores (the refinement check: calibration velocities
    only; S2 and its members: ``s2_velocities``, Amendment 5)."""
    if stage in REFINEMENT_STAGES:
        return list(study["refinement_velocities"])
    if base_stage(stage) == "s2":
        return list(study.get("s2_velocities", study["velocities"]))
    return list(study["velocities"])


def setting_velocities(study, stage, setting, winner=None):
    """The impact velocities of the runs of run setting ``setting`` (a dynamic name) in
    ``stage``: the stage's (:func:`stage_velocities`), except in an S2 member stage, where
    today's model on an ``s2_reference_members`` member and the S2 ``winner`` (its run
    setting, once the S2 table is kept) run at every velocity of the study, for the
    held-out checks (Amendment 5.3-5.4)."""
    velocities = stage_velocities(study, stage)
    if not stage.startswith(S2_MEMBER_PREFIX):
        return velocities
    k = int(stage[len(S2_MEMBER_PREFIX) :])
    today = today_candidate(study["factors"]).dynamic
    reference = k in study.get("s2_reference_members", range(len(study["s2_members"])))
    if setting == winner or (setting == today and reference):
        return list(study["velocities"])
    return velocities


def candidate_members(candidate_index, members, reference_members=None):
    """The S2 member indices whose runs the held-out checks read for the ``candidate_index``-th
    candidate of the held-out report (Amendment 5.4): all ``members`` for the winner (0),
    ``reference_members`` (default all) for every later candidate."""
    reference = list(range(members)) if reference_members is None else [int(k) for k in reference_members]
    if not reference or not all(0 <= k < members for k in reference):
        raise EnsembleInputError(f"reference members {reference}: must be indices of the {members} S2 members")
    return list(range(members)) if candidate_index == 0 else reference


def held_out_members(study, candidate_index):
    """:func:`candidate_members` of the study's S2 members and ``s2_reference_members``."""
    return candidate_members(candidate_index, len(study["s2_members"]), study.get("s2_reference_members"))


def best_per_pair(frame):
    """The best-ranked admissible candidate of each (rate measure, memory) pair of a stage
    table (a frame with ``candidate``, ``rank``, ``admissible``, ``strain_rate_measure``,
    ``strain_rate_memory``), in the order of the pairs' best ranks."""
    ranked = frame[(frame["admissible"] == 1) & (frame["rank"] > 0)].sort_values(["rank", "candidate"])
    return list(ranked.drop_duplicates(["strain_rate_measure", "strain_rate_memory"])["candidate"])


def stage_candidates(study, stage, previous_table=None):
    """The candidates a stage scores: S1b the ones the S1a table selected, then today's
    model; the refinement check the best admissible of each measure x memory pair of S1a
    (Amendment 2.3), then today's model.  ``previous_table``: the previous stage's table
    as a frame or CSV path (:func:`table_frame`'s columns).  S1a's are screened by the
    gates instead (the workflow's checkpoints)."""
    import pandas as pd

    stage = base_stage(stage)
    if stage not in PREVIOUS_STAGE:
        raise EnsembleInputError(f"stage {stage!r} takes its candidates from the gates, not from a table")
    if previous_table is None:
        raise EnsembleInputError(f"stage {stage}: the {PREVIOUS_STAGE[stage]} table is needed")
    frame = previous_table if isinstance(previous_table, pd.DataFrame) else pd.read_csv(previous_table)
    needed = {"candidate", "selected"}
    if stage in REFINEMENT_STAGES:
        needed = {"candidate", "rank", "admissible", "strain_rate_measure", "strain_rate_memory"}
    missing = needed - set(frame.columns)
    if missing:
        raise EnsembleInputError(f"{previous_table}: not a stage table (no column {sorted(missing)})")
    known = {c.name: c for c in candidates(study["factors"])}
    names = best_per_pair(frame) if stage in REFINEMENT_STAGES else frame.loc[frame["selected"] == 1, "candidate"]
    chosen = [known[n] for n in names if n in known]
    if not chosen:
        raise EnsembleInputError(f"{previous_table}: no candidate selected for {stage}")
    if stage in REFINEMENT_STAGES:  # Amendment 2.3: the eight pairs' best, no reference run
        return chosen
    today = today_candidate(study["factors"])
    return chosen + ([today] if today not in chosen else [])


def candidates(factors):
    """The full factorial of §1 (measure × memory × damping level × fragment rule)."""
    return [
        Candidate(m, mem, lv.damping, lv.local_damping, rule)
        for m, mem, lv, rule in itertools.product(
            factors["strain_rate_measure"], factors["strain_rate_memory"], factors["damping"], factors["fragment_rule"]
        )
    ]


def dynamic_candidates(factors):
    """The run settings: one per (measure, memory, damping level), in factorial order."""
    out = {}
    for c in candidates(factors):
        out.setdefault(c.dynamic, c)
    return list(out.values())


# ---------------------------------------------------------------------------
