"""a user can be disabled: users.disabled_at (NULL: enabled)

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-17

A disabled user cannot log in and their tokens are refused (gcs.users); the time says when an
admin disabled them. NULL in rows from before: enabled.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("users") as t:
        t.add_column(sa.Column("disabled_at", sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("users") as t:
        t.drop_column("disabled_at")
