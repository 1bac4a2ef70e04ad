"""The rating page as a Flask application.

Why Flask: the work behind a request is blocking (simulating and encoding the next trial, or joining the
robot's control-loop thread), which Flask's synchronous views express directly; it is a well-kept project
(Pallets) whose ``send_file`` answers the Range requests a ``<video>`` element makes, and whose Jinja templates
escape what they show. One operator rates on one machine, so ``serve`` runs Werkzeug's threaded WSGI server
(Flask's own) on localhost; ``create_app`` returns a plain WSGI app for any other server (waitress, gunicorn).

Routes: ``GET /`` the page; ``GET /api/state`` what it shows (JSON); ``POST /api/rate`` with
``{"trial": n, "rating": r}`` ends trial ``n`` with rating ``r`` and answers the next trial's state (400 for a
rating that is not -2..2, 409 for a trial that is not on show); ``GET /video/<n>`` the video of trial ``n``
(the one on show).
"""

from __future__ import annotations

from typing import Any

from sbx_fast.feedback.page import PAGE
from sbx_fast.feedback.session import FeedbackSession, RatingError, StaleTrialError

__all__ = ["create_app", "serve", "BUTTONS"]

#: (rating, element id suffix, label) of the five buttons
BUTTONS = ((-2, "m2", "-2 bad"), (-1, "m1", "-1"), (0, "0", "0"), (1, "p1", "+1"), (2, "p2", "+2 good"))


def create_app(session: FeedbackSession) -> Any:
    """
    :param session: the rating run the page drives
    :return: the Flask application (a WSGI app)
    """
    from flask import Flask, abort, jsonify, render_template_string, request, send_file

    app = Flask("sbx_fast.feedback")
    app.config["session"] = session
    app.json.sort_keys = False  # the parameters in the oscillator's order

    @app.get("/")
    def index() -> Any:
        return render_template_string(PAGE, state=session.state(), buttons=BUTTONS)

    @app.get("/api/state")
    def api_state() -> Any:
        return jsonify(session.state())

    @app.post("/api/rate")
    def rate() -> Any:
        body = request.get_json(silent=True)
        if not isinstance(body, dict) or "trial" not in body or "rating" not in body:
            return jsonify(error='send JSON {"trial": <number on show>, "rating": <-2..2>}'), 400
        try:
            session.rate(body["trial"], body["rating"])
        except RatingError as e:
            return jsonify(error=str(e)), 400
        except StaleTrialError as e:
            return jsonify(error=str(e)), 409
        return jsonify(session.state())

    @app.get("/video/<int:number>")
    def video(number: int) -> Any:
        current = session.current
        if current is None or current.number != number or current.media.video is None:
            abort(404)
        mimetype = "video/webm" if current.media.video.endswith(".webm") else "video/mp4"
        return send_file(current.media.video, mimetype=mimetype, conditional=True, max_age=0)

    return app


def serve(app: Any, host: str = "127.0.0.1", port: int = 5000, ready: Any = None) -> None:
    """
    Serve the app until interrupted (Werkzeug's threaded server).

    :param app: from ``create_app``
    :param host: the address to listen on (``0.0.0.0``: every interface, e.g. a tablet next to the robot)
    :param port: the port (0: any free one)
    :param ready: called as ``ready(url)`` once the server listens (the CLI prints the address)
    """
    from werkzeug.serving import make_server

    server = make_server(host, port, app, threaded=True)
    url = f"http://{host}:{server.server_port}/"
    if ready is not None:
        ready(url)
    try:
        server.serve_forever()
    finally:
        server.server_close()
