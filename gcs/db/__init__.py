"""Database: SQLAlchemy 2 models and the session factory (SQLite by default)."""
