"""What the three services (firmware_sitl, companion, gcs) share, and nothing else.

The bottom layer: it imports none of them and none of the ``ecoswarm`` harness (import-linter
contract in pyproject.toml). ``signing``: MAVLink 2 signing logic, role-neutral; ``keys``: the
signing key store and ``ecoswarm keys``; ``log_redact``: secrets kept out of logs;
``link_uri``: the link URI grammar and the one ``LinkError``; ``sockets``: binding a link's
listening socket; ``guided``: how long a stalled GUIDED stream is flown on (SITL and companion);
``durable``: a file replaced atomically and fsynced (file and directory).
"""
