-- The GCS database schema as ecoswarm made it before migrations (create_all of gcs/db/models.py
-- at commit ef4f429, flights.end_reason included): what tests/unit/test_db_migrations.py adopts.
CREATE TABLE users (
	id INTEGER NOT NULL,
	username VARCHAR(64) NOT NULL,
	password_hash VARCHAR(256) NOT NULL,
	role VARCHAR(16) NOT NULL,
	must_change_password BOOLEAN NOT NULL,
	created_at DATETIME NOT NULL,
	PRIMARY KEY (id)
);
CREATE UNIQUE INDEX ix_users_username ON users (username);
CREATE TABLE missions (
	id INTEGER NOT NULL,
	name VARCHAR(128) NOT NULL,
	body JSON NOT NULL,
	created_by VARCHAR(64) NOT NULL,
	created_at DATETIME NOT NULL,
	updated_at DATETIME NOT NULL,
	state VARCHAR(16) NOT NULL,
	PRIMARY KEY (id)
);
CREATE TABLE audit (
	id INTEGER NOT NULL,
	at DATETIME NOT NULL,
	username VARCHAR(64) NOT NULL,
	action VARCHAR(64) NOT NULL,
	target VARCHAR(64) NOT NULL,
	detail JSON NOT NULL,
	outcome VARCHAR(32) NOT NULL,
	message TEXT NOT NULL,
	PRIMARY KEY (id)
);
CREATE INDEX ix_audit_at ON audit (at);
CREATE TABLE flights (
	id INTEGER NOT NULL,
	sysid INTEGER NOT NULL,
	started_at DATETIME NOT NULL,
	ended_at DATETIME,
	path VARCHAR(512) NOT NULL,
	frames INTEGER NOT NULL,
	end_reason VARCHAR(128),
	PRIMARY KEY (id)
);
CREATE INDEX ix_flights_sysid ON flights (sysid);
CREATE TABLE tokens (
	token_hash VARCHAR(64) NOT NULL,
	user_id INTEGER NOT NULL,
	expires_at DATETIME NOT NULL,
	PRIMARY KEY (token_hash),
	FOREIGN KEY(user_id) REFERENCES users (id) ON DELETE CASCADE
);
CREATE INDEX ix_tokens_user_id ON tokens (user_id);
