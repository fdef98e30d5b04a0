"""schemathesis against the real console's own OpenAPI, signed in as an admin, on SQLite and PostgreSQL: whatever
it sends, no 5xx and no response outside the schema (documented bodies and content types)."""

from __future__ import annotations

import hypothesis
import pytest
import requests
import schemathesis
from hypothesis import HealthCheck
from schemathesis import checks

from tests.support import LiveServer

pytestmark = pytest.mark.slow

EXAMPLES_PER_OPERATION = 10
CHECKS = [checks.not_a_server_error, checks.response_schema_conformance, checks.content_type_conformance]
# Signing out or in would change the session every later request relies on; the auth tests cover them.
SKIPPED = {("POST", "/api/auth/logout"), ("POST", "/api/auth/login")}


def signed_in_session(live: LiveServer) -> requests.Session:
    """A requests session carrying the test admin's session cookie and CSRF header."""
    with live.http("admin") as client:
        cookies, headers = dict(client.cookies), dict(client.headers)
    session = requests.Session()
    session.cookies.update(cookies)
    session.headers["X-CSRF-Token"] = headers["x-csrf-token"]
    return session


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_fuzzed_requests_get_no_server_error_and_match_the_schema(own_flight):
    settings, _ = own_flight
    failures: list[str] = []
    tried = 0
    with LiveServer(settings) as live:
        session = signed_in_session(live)
        schema = schemathesis.openapi.from_dict(live.app.openapi())
        for result in schema.get_all_operations():
            operation = result.ok()
            if (operation.method.upper(), operation.path) in SKIPPED:
                continue
            tried += 1

            @hypothesis.settings(
                max_examples=EXAMPLES_PER_OPERATION,
                deadline=None,
                database=None,
                derandomize=True,
                suppress_health_check=list(HealthCheck),
                phases=[hypothesis.Phase.explicit, hypothesis.Phase.generate],
            )
            @hypothesis.given(case=operation.as_strategy())
            def fuzz(case) -> None:
                case.call_and_validate(base_url=live.url, session=session, checks=CHECKS, timeout=60)

            try:
                fuzz()
            except (
                Exception,
                BaseExceptionGroup,
            ) as error:  # collect every operation's failure, then report them together
                failures.append(f"{operation.method.upper()} {operation.path}: {str(error)[:1500]}")
        # The session is still an admin's after everything the fuzzer did.
        assert session.get(f"{live.url}/api/auth/me").status_code == 200
    assert tried >= 10, "the console's OpenAPI lists the API's operations"
    assert not failures, "\n\n".join(failures)
