"""Alembic migrations of the GCS database (SQLite and PostgreSQL), run at start-up by
gcs.db.migrate (``upgrade head``); revisions in ``versions/``, oldest first."""
