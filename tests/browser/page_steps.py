"""Steps the browser tests share, as an operator does them on the page."""

from __future__ import annotations


def first_log_in(page, new_password: str = "operator-pass-1") -> None:  # noqa: ANN001
    """Log in as the first-run admin (admin / admin) and set the required new password."""
    page.fill("#login-user", "admin")
    page.fill("#login-pass", "admin")
    page.click("#login-form button[type=submit]")
    page.wait_for_selector("#password-form:not([hidden])")
    page.fill("#pw-new", new_password)
    page.click("#password-form button[type=submit]")
    page.wait_for_selector("#login", state="hidden")
