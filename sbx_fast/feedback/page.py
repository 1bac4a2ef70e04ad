"""The rating page (one HTML template: Jinja for the first view, a little JavaScript for the next ones)."""

from __future__ import annotations

__all__ = ["PAGE"]

PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>sbx_fast: rate the gait</title>
<style>
  body { font-family: system-ui, sans-serif; margin: 1.2em auto; max-width: 60em; color: #222; }
  h1 { font-size: 1.3em; margin: 0 0 .4em 0; }
  .row { display: flex; gap: 1.5em; align-items: flex-start; flex-wrap: wrap; }
  video, .robot { width: 480px; max-width: 100%; background: #111; border-radius: 4px; }
  .robot { color: #eee; padding: 2em 1em; box-sizing: border-box; }
  .buttons { margin: .8em 0; display: flex; gap: .5em; }
  .buttons button { font-size: 1.1em; padding: .5em 1em; border: 1px solid #888; border-radius: 4px; cursor: pointer; }
  .buttons button:disabled { opacity: .4; cursor: wait; }
  #rate-m2 { background: #d7301f; color: white; } #rate-m1 { background: #fc8d59; }
  #rate-0 { background: #eeeeee; } #rate-p1 { background: #91cf60; } #rate-p2 { background: #1a9850; color: white; }
  table { border-collapse: collapse; font-size: .9em; } td, th { padding: .15em .6em; text-align: right; }
  th { text-align: left; font-weight: 600; } .muted { color: #777; font-size: .9em; }
  #status { min-height: 1.3em; }
</style>
</head>
<body>
<h1>Rate the gait &mdash; trial <span id="trial">{{ state.trial }}</span></h1>
<div class="muted"><span id="runner">{{ state.runner }}</span> &middot; study <span id="study">{{ state.study }}</span>
  &middot; <span id="rated">{{ state.rated }}</span> rated &middot; CMA-ES generation <span id="generation">{{ state.generation
  }}</span> (population <span id="population">{{ state.population_size }}</span>)</div>
<div class="row">
  <div>
    {% if state.video %}
    <video id="video" src="{{ url_for('video', number=state.trial) }}" autoplay muted loop playsinline></video>
    {% else %}
    <div id="video" class="robot">{{ state.message }}</div>
    {% endif %}
    <div class="buttons">
      {% for value, name, label in buttons %}
      <button id="rate-{{ name }}" class="rate" data-rating="{{ value }}" onclick="rate({{ value }})">{{ label }}</button>
      {% endfor %}
    </div>
    <div id="status" class="muted">{{ state.message }}</div>
    <svg id="ratings" width="480" height="64" role="img" aria-label="ratings so far"></svg>
  </div>
  <div>
    <h2 style="font-size:1em">Best so far: trial <span id="best-trial">{{ state.best.trial if state.best else "-" }}</span>,
      rating <span id="best-rating">{{ state.best.rating if state.best else "-" }}</span></h2>
    <table id="best-params">{% if state.best %}{% for k, v in state.best.params.items() %}
      <tr><th>{{ k }}</th><td>{{ "%.4g"|format(v) }}</td></tr>{% endfor %}{% endif %}</table>
    <h2 style="font-size:1em">This trial</h2>
    <table id="params">{% for k, v in state.params.items() %}
      <tr><th>{{ k }}</th><td>{{ "%.4g"|format(v) }}</td></tr>{% endfor %}</table>
  </div>
</div>
<script>
let state = {{ state | tojson }};
const videoUrl = n => "{{ url_for('video', number=0) }}".replace(/0$/, String(n));
function table(id, params) {
  const t = document.getElementById(id);
  t.innerHTML = "";
  for (const [k, v] of Object.entries(params || {})) {
    const row = t.insertRow(); const th = document.createElement("th"); th.textContent = k; row.appendChild(th);
    row.insertCell().textContent = String(Number(Number(v).toPrecision(4)));
  }
}
function chart(ratings) {
  const svg = document.getElementById("ratings"), w = 480, h = 64, n = Math.max(ratings.length, 50), bw = w / n;
  const colors = {"-2": "#d7301f", "-1": "#fc8d59", "0": "#bbbbbb", "1": "#91cf60", "2": "#1a9850"};
  let s = `<line x1="0" y1="${h / 2}" x2="${w}" y2="${h / 2}" stroke="#999" stroke-width="0.5"/>`;
  ratings.slice(-n).forEach((r, i) => {
    const y = r >= 0 ? h / 2 - r * h / 4.4 : h / 2, height = Math.max(Math.abs(r) * h / 4.4, 1);
    s += `<rect x="${i * bw}" y="${y}" width="${Math.max(bw - 1, 1)}" height="${height}" fill="${colors[r]}"/>`;
  });
  svg.innerHTML = s;
}
function show(s) {
  state = s;
  for (const k of ["trial", "rated", "generation", "runner", "study"]) document.getElementById(k).textContent = s[k];
  document.getElementById("best-trial").textContent = s.best ? s.best.trial : "-";
  document.getElementById("best-rating").textContent = s.best ? s.best.rating : "-";
  table("best-params", s.best ? s.best.params : {});
  table("params", s.params);
  const video = document.getElementById("video");
  if (s.video) { video.src = videoUrl(s.trial); video.play().catch(() => {}); } else { video.textContent = s.message; }
  document.getElementById("status").textContent = s.message;
  chart(s.ratings);
}
async function rate(rating) {
  const buttons = document.querySelectorAll("button.rate");
  buttons.forEach(b => b.disabled = true);
  document.getElementById("status").textContent = `rated ${rating}: preparing the next trial...`;
  try {
    const r = await fetch("{{ url_for('rate') }}", {method: "POST", headers: {"Content-Type": "application/json"},
                                                   body: JSON.stringify({trial: state.trial, rating: rating})});
    const answer = await r.json();
    if (r.ok) { show(answer); }
    else {
      document.getElementById("status").textContent = answer.error;
      if (r.status === 409) show(await (await fetch("{{ url_for('api_state') }}")).json());
    }
  } catch (e) { document.getElementById("status").textContent = "the server did not answer: " + e; }
  buttons.forEach(b => b.disabled = false);
}
chart(state.ratings);
</script>
</body>
</html>
"""
