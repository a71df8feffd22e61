"""The store's tables (SQLAlchemy Core), one schema for SQLite and PostgreSQL.

What a therapist keeps about a patient, under a random pseudonymous id and
nothing that names them (docs/store.md): ROM and path maps, prescriptions (a
plan of exercises), sessions, trials, each trial's events and metrics. A trial's raw
telemetry is a file beside the database (pygard.store.telemetry), referenced
here by its SHA-256, so the database stays small.

Times are UTC without a zone (``DateTime``), microseconds kept on both
engines; floats are double precision on both. The migrations under
``migrations/versions`` build exactly these tables (a test compares them on
both engines), so a change here is a new migration there.
"""
from __future__ import annotations

import sqlalchemy as sa

metadata = sa.MetaData(naming_convention={
    "ix": "ix_%(table_name)s_%(column_0_N_name)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
})

ID = sa.String(16)  # pseudonymous ids: a kind letter, '-', Crockford base32 (pygard.store.ids)

patients = sa.Table(
    "patients", metadata,
    sa.Column("id", ID, primary_key=True),
    sa.Column("created_at", sa.DateTime(), nullable=False),
    sa.Column("affected_side", sa.String(8), nullable=False),   # left | right | both
    sa.Column("affected_limb", sa.String(16), nullable=False),  # pygard.store.records.LIMBS
)

maps = sa.Table(
    "maps", metadata,
    sa.Column("id", ID, primary_key=True),
    sa.Column("patient_id", ID, sa.ForeignKey("patients.id", ondelete="CASCADE"), nullable=False, index=True),
    sa.Column("created_at", sa.DateTime(), nullable=False),
    sa.Column("kind", sa.String(8), nullable=False),            # rom (a recorded closed path) | path
    sa.Column("label", sa.String(64), nullable=False),
    sa.Column("points_mm", sa.JSON(), nullable=False),          # [[x, y], ...]
    sa.Column("res_mm", sa.Double(), nullable=False),
    sa.Column("extent_mm", sa.JSON(), nullable=False),          # [x0, x1, y0, y1]
    sa.Column("band_mm", sa.Double(), nullable=True),           # path: the band's width
    sa.Column("closed", sa.Boolean(), nullable=False),
    sa.Column("source_trial_id", ID, nullable=True),            # the trial that recorded a ROM
)

prescriptions = sa.Table(
    "prescriptions", metadata,
    sa.Column("id", ID, primary_key=True),
    sa.Column("patient_id", ID, sa.ForeignKey("patients.id", ondelete="CASCADE"), nullable=False, index=True),
    sa.Column("created_at", sa.DateTime(), nullable=False),
    sa.Column("title", sa.String(80), nullable=False),
    sa.Column("active", sa.Boolean(), nullable=False),
)

exercises = sa.Table(
    "exercises", metadata,
    sa.Column("prescription_id", ID, sa.ForeignKey("prescriptions.id", ondelete="CASCADE"), primary_key=True),
    sa.Column("position", sa.Integer(), primary_key=True),      # 0, 1, ... in the plan's order
    sa.Column("activity", sa.String(40), nullable=False),       # a game or the mode itself
    sa.Column("mode", sa.String(16), nullable=False),           # pygard.core.MODES
    sa.Column("map_ref", sa.String(64), nullable=True),         # pygard.store.records.parse_map_ref
    sa.Column("params", sa.JSON(), nullable=False),
    sa.Column("duration_s", sa.Double(), nullable=True),        # one of duration_s, repetitions
    sa.Column("repetitions", sa.Integer(), nullable=True),
)

sessions = sa.Table(
    "sessions", metadata,
    sa.Column("id", ID, primary_key=True),
    sa.Column("patient_id", ID, sa.ForeignKey("patients.id", ondelete="CASCADE"), nullable=False),
    sa.Column("prescription_id", ID, sa.ForeignKey("prescriptions.id", ondelete="SET NULL"), nullable=True),
    sa.Column("started_at", sa.DateTime(), nullable=False),
    sa.Column("ended_at", sa.DateTime(), nullable=True),
    sa.Column("device", sa.String(64), nullable=False),
    sa.Column("end_reason", sa.String(16), nullable=True),
    sa.Index("ix_sessions_patient_started", "patient_id", "started_at"),
)

trials = sa.Table(
    "trials", metadata,
    sa.Column("id", ID, primary_key=True),
    sa.Column("session_id", ID, sa.ForeignKey("sessions.id", ondelete="CASCADE"), nullable=False),
    sa.Column("exercise", sa.Integer(), nullable=True),         # position in the session's prescription
    sa.Column("started_at", sa.DateTime(), nullable=False),
    sa.Column("ended_at", sa.DateTime(), nullable=True),        # NULL while recording (or until recovered)
    sa.Column("activity", sa.String(40), nullable=False),
    sa.Column("mode", sa.String(16), nullable=False),
    sa.Column("map_ref", sa.String(64), nullable=True),
    sa.Column("params", sa.JSON(), nullable=False),
    sa.Column("target_x_mm", sa.Double(), nullable=True),
    sa.Column("target_y_mm", sa.Double(), nullable=True),
    sa.Column("score", sa.Double(), nullable=True),
    sa.Column("success", sa.Boolean(), nullable=True),
    sa.Column("assistance_level", sa.Double(), nullable=True),  # 0 (none) .. 1 (full)
    sa.Column("end_reason", sa.String(16), nullable=True),      # completed | stopped | error | interrupted
    sa.Column("rate_hz", sa.Double(), nullable=False),
    sa.Column("telemetry_sha256", sa.String(64), nullable=True, index=True),
    sa.Column("telemetry_rows", sa.Integer(), nullable=True),
    sa.Column("telemetry_bytes", sa.BigInteger(), nullable=True),
    sa.Column("metrics_params", sa.JSON(), nullable=True),      # what the stored metrics were computed with
    sa.Index("ix_trials_session_started", "session_id", "started_at"),
)

trial_metrics = sa.Table(
    "trial_metrics", metadata,
    sa.Column("trial_id", ID, sa.ForeignKey("trials.id", ondelete="CASCADE"), primary_key=True),
    sa.Column("name", sa.String(40), primary_key=True),         # pygard.metrics.METRIC_INFO
    sa.Column("value", sa.Double(), nullable=True),             # NULL exactly when reason says why
    sa.Column("reason", sa.String(200), nullable=True),
)

# What happened during a trial, in order: a game's outcomes (a reach, a
# ball, a maze level), its difficulty changes (the adaptation log), the
# device stopping under it. Few per second at most: each is written when it
# happens, so a crash keeps every event before it.
trial_events = sa.Table(
    "trial_events", metadata,
    sa.Column("trial_id", ID, sa.ForeignKey("trials.id", ondelete="CASCADE"), primary_key=True),
    sa.Column("seq", sa.Integer(), primary_key=True),            # 0, 1, ... in the order they happened
    sa.Column("t_s", sa.Double(), nullable=True),                # on the telemetry's clock (its t_s column)
    sa.Column("kind", sa.String(40), nullable=False),            # outcome, adapt, level_set, ... (a token)
    sa.Column("data", sa.JSON(), nullable=False),                # the event's fields (pygard.store.records.params)
)

# Telemetry files of erased patients still to be removed: written in the
# erasure's transaction, emptied once the files are gone (also on the next open
# after a crash), so an erasure never leaves a file behind.
pending_deletions = sa.Table(
    "pending_deletions", metadata,
    sa.Column("file", sa.String(200), primary_key=True),       # relative to the telemetry folder
    sa.Column("requested_at", sa.DateTime(), nullable=False),
)
