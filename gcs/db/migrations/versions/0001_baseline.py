"""baseline: the schema as it was when migrations began (gcs.db.baseline)

Revision ID: 0001
Revises:
Create Date: 2026-05-20

A database made before migrations (``create_all``, no ``alembic_version``) that matches this
schema is stamped 0001 instead (gcs.db.migrate.adopt).
"""

from __future__ import annotations

from alembic import op

from gcs.db.baseline import BASELINE

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    BASELINE.create_all(op.get_bind())


def downgrade() -> None:
    BASELINE.drop_all(op.get_bind())
