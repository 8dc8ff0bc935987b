"""which GCS recorded a flight and which runs a mission: several GCS processes on one database

Revision ID: 0002
Revises: 0001
Create Date: 2026-05-20

Start-up recovery closes only its own open flights and interrupts only its own missions
(gcs.db.recovery); a mission being executed by one GCS cannot be started by another
(gcs.db.ownership.claim_mission). NULL in rows from before: treated as this GCS's.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("flights") as t:
        t.add_column(sa.Column("recorded_by", sa.String(64), nullable=True))
    with op.batch_alter_table("missions") as t:
        t.add_column(sa.Column("run_by", sa.String(64), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("missions") as t:
        t.drop_column("run_by")
    with op.batch_alter_table("flights") as t:
        t.drop_column("recorded_by")
