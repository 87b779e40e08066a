"""The one resend schedule of the session and the probe (hyd_msgs_util/resend.py), on a fake
clock-free server: which attempts are made, when it gives up, and that each resend is said."""
from hyd_msgs_util.resend import RESEND_FIRST_S, resend_until_answered


class Server:
    """Answers the `answer_at`-th request (1-based) at once, none before it; records the waits."""

    def __init__(self, answer_at):
        self.answer_at, self.sent, self.waits = answer_at, 0, []

    def send(self):
        self.sent += 1
        return self.sent

    def answered(self, request, seconds):
        self.waits.append(seconds)
        return request == self.answer_at


def test_sent_again_after_one_then_two_seconds_until_answered():
    server, said = Server(answer_at=3), []
    assert resend_until_answered(server.send, server.answered, 60.0, said.append) == 3
    assert said == [RESEND_FIRST_S, 2 * RESEND_FIRST_S]        # each resend said, with its wait
    assert [round(w) for w in server.waits] == [1, 2, 4]


def test_gives_up_when_the_timeout_is_spent():
    server, said = Server(answer_at=None), []
    waits = []

    def answered(request, seconds):   # a silent server: time passes while it is waited for
        waits.append(seconds)
        import time
        time.sleep(seconds)
        return False
    assert resend_until_answered(server.send, answered, 0.05, said.append) is None
    assert server.sent == 1 and said == [] and 0.0 < waits[0] <= 0.05   # the timeout caps the wait
