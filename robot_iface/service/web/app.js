// artimap operator page: plain JavaScript, no build step. Talks to the service's JSON API
// (/api/...) over HTTP; see docs/operator.md. Pointer events serve mouse, pen and touch alike.
"use strict";

(function () {
  const $ = (id) => document.getElementById(id);
  const img = $("frame");
  const canvas = $("overlay");
  const ctx = canvas.getContext("2d");
  const tokenInput = $("token");

  const state = {
    frame: null, // the last GET /api/frame answer
    mode: "teach", // "teach" | "repeat"
    corners: [], // teach: corner clicks [u, v]
    selected: null, // teach: the selected candidate {candidate, corners_px}
    handle: null, // handle click [u, v]
    handlePoint: null, // its 3D point (informative)
    model: null, // teach: the chosen model
    looking: false,
    busy: false,
    task: null, // status.task
    taskFrame: null, // the frame a task was started from (its shape is drawn on it)
    lastTaskId: null,
    submitting: false,
  };
  window.artimap = state; // for tests and debugging

  tokenInput.value = localStorage.getItem("artimap-token") || "";
  $("settings").open = !tokenInput.value; // ask for the token until one is entered
  tokenInput.addEventListener("change", () => {
    localStorage.setItem("artimap-token", tokenInput.value.trim());
  });

  function say(text, kind) {
    $("message").textContent = text;
    $("status").className = kind || "";
  }

  async function api(method, path, body) {
    const headers = {};
    const token = tokenInput.value.trim();
    if (token) headers["Authorization"] = "Bearer " + token;
    if (body !== undefined) headers["Content-Type"] = "application/json";
    const resp = await fetch(path, {
      method,
      headers,
      body: body === undefined ? undefined : JSON.stringify(body),
      cache: "no-store",
    });
    let data = null;
    try {
      data = await resp.json();
    } catch (e) {
      data = { error: "bad_reply", message: "the service sent no JSON (" + resp.status + ")" };
    }
    if (!resp.ok) {
      const err = new Error(data.message || resp.statusText);
      err.code = data.error;
      err.status = resp.status;
      throw err;
    }
    return data;
  }

  function requestId() {
    return (
      Date.now().toString(36) + "-" + Math.random().toString(36).slice(2, 10)
    );
  }

  // drawing -----------------------------------------------------------------------------------
  function poly(points, colour, width, dashed) {
    if (!points || points.length < 2) return;
    ctx.save();
    ctx.strokeStyle = colour;
    ctx.lineWidth = width;
    ctx.setLineDash(dashed ? [10, 6] : []);
    ctx.beginPath();
    points.forEach((p, i) => (i ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1])));
    ctx.closePath();
    ctx.stroke();
    ctx.restore();
  }

  function marker(p, colour, label) {
    ctx.save();
    ctx.strokeStyle = colour;
    ctx.fillStyle = colour;
    ctx.lineWidth = 3;
    ctx.beginPath();
    ctx.arc(p[0], p[1], 9, 0, 2 * Math.PI);
    ctx.stroke();
    ctx.beginPath();
    ctx.moveTo(p[0] - 14, p[1]);
    ctx.lineTo(p[0] + 14, p[1]);
    ctx.moveTo(p[0], p[1] - 14);
    ctx.lineTo(p[0], p[1] + 14);
    ctx.stroke();
    if (label) {
      ctx.font = "bold 16px system-ui, sans-serif";
      ctx.fillText(label, p[0] + 12, p[1] - 12);
    }
    ctx.restore();
  }

  function draw() {
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    const f = state.frame;
    if (!f) return;
    const css = getComputedStyle(document.documentElement);
    const cand = css.getPropertyValue("--cand").trim();
    const known = css.getPropertyValue("--known").trim();
    const sel = css.getPropertyValue("--sel").trim();
    f.candidates.forEach((c) => poly(c.corners_px, cand, 2, false));
    f.known.forEach((k) => poly(k.corners_px, known, 4, true)); // on top: often the same front
    if (state.selected) poly(state.selected.corners_px, sel, 5, false);
    if (state.task && state.task.shape_px && state.taskFrame === f.frame) {
      poly(state.task.shape_px, sel, 5, false);
    }
    state.corners.forEach((p, i) => marker(p, sel, "corner " + (i + 1)));
    if (state.handle) marker(state.handle, "#ff3df2", "handle");
  }

  // state of the controls ---------------------------------------------------------------------
  function update() {
    const idle = !state.busy && !state.submitting;
    $("step-corners").classList.toggle("done", !!state.selected);
    $("step-handle").classList.toggle("done", !!(state.selected && state.handle));
    $("step-model").classList.toggle("done", !!state.model);
    document.querySelectorAll("[data-model]").forEach((b) => {
      b.classList.toggle("chosen", b.dataset.model === state.model);
      b.setAttribute("aria-pressed", b.dataset.model === state.model ? "true" : "false");
    });
    $("teach").disabled = !(idle && state.selected && state.handle && state.model);
    $("open").disabled = !(idle && state.handle && state.mode === "repeat");
    $("close").disabled = $("open").disabled;
    $("look").setAttribute("aria-pressed", state.looking ? "true" : "false");
    document.body.dataset.busy = state.busy ? "true" : "false";
    document.body.dataset.frame = state.frame ? state.frame.frame : "";
    document.body.dataset.selected = state.selected ? String(state.selected.candidate) : "";
    document.body.dataset.handle = state.handle ? "true" : "";
    draw();
  }

  function resetClicks() {
    state.corners = [];
    state.selected = null;
    state.handle = null;
    state.handlePoint = null;
    update();
  }

  // frames ------------------------------------------------------------------------------------
  async function refresh() {
    say("Taking a picture…");
    try {
      const f = await api("GET", "/api/frame");
      await new Promise((resolve, reject) => {
        img.onload = resolve;
        img.onerror = () => reject(new Error("the image could not be loaded"));
        img.src = f.image;
      });
      canvas.width = f.width;
      canvas.height = f.height;
      state.frame = f;
      resetClicks();
      const n = f.candidates.length;
      say(
        n
          ? n + " door candidate" + (n > 1 ? "s" : "") + " detected" +
              (f.known.length ? ", " + f.known.length + " known" : "")
          : "No door detected here: use “Look at…” or move the robot"
      );
    } catch (e) {
      say("Could not get an image: " + e.message, "error");
    }
    update();
  }

  function toPixel(ev) {
    const r = canvas.getBoundingClientRect();
    return [
      ((ev.clientX - r.left) / r.width) * canvas.width,
      ((ev.clientY - r.top) / r.height) * canvas.height,
    ];
  }

  async function onClick(ev) {
    ev.preventDefault();
    if (!state.frame) return;
    const p = toPixel(ev);
    const fid = state.frame.frame;
    if (state.looking) {
      state.looking = false;
      try {
        await api("POST", "/api/look", { frame: fid, pixel: p });
        await refresh();
      } catch (e) {
        say("Cannot look there: " + e.message, "error");
      }
      update();
      return;
    }
    if (state.mode === "teach" && !state.selected) {
      state.corners.push(p);
      update();
      if (state.corners.length === 2) {
        try {
          const s = await api("POST", "/api/select", { frame: fid, corners: state.corners });
          state.selected = s;
          say(
            "Selected a front of " + s.width_m.toFixed(2) + " × " + s.height_m.toFixed(2) +
              " m: now click its handle"
          );
        } catch (e) {
          say(e.message, "error");
        }
        state.corners = [];
        update();
      }
      return;
    }
    state.handle = p;
    update();
    try {
      const got = await api("POST", "/api/point", { frame: fid, pixel: p });
      state.handlePoint = got.point;
      say(
        "Handle at (" + got.point.map((v) => v.toFixed(2)).join(", ") + ") m" +
          (got.depth ? "" : " — no depth there, using the front behind it") +
          (state.mode === "teach" ? ": choose how it moves" : ": press OPEN or CLOSE")
      );
    } catch (e) {
      say(e.message, "error");
    }
    update();
  }

  canvas.addEventListener("pointerup", onClick);
  canvas.addEventListener("contextmenu", (ev) => ev.preventDefault());

  // commands ----------------------------------------------------------------------------------
  async function command(path, body, what) {
    if (state.submitting || state.busy) return; // no double submissions from this page
    state.submitting = true;
    update();
    try {
      const r = await api("POST", path, { request_id: requestId(), ...body });
      state.taskFrame = state.frame ? state.frame.frame : null;
      state.task = r.task; // the accepted task (r.accepted is its id)
      state.busy = true;
      say(what + " started");
    } catch (e) {
      say(e.message, "error");
    } finally {
      state.submitting = false;
      update();
    }
    poll();
  }

  $("teach").addEventListener("click", () => {
    if (!state.frame || !state.selected || !state.handle || !state.model) return;
    command(
      "/api/teach",
      {
        frame: state.frame.frame,
        corners: [state.selected.corners_px[0], state.selected.corners_px[2]],
        handle: state.handle,
        model: state.model,
      },
      "Teaching"
    );
  });
  ["open", "close"].forEach((action) =>
    $(action).addEventListener("click", () => {
      if (!state.frame || !state.handle) return;
      command(
        "/api/operate",
        { frame: state.frame.frame, handle: state.handle, action },
        action === "open" ? "Opening" : "Closing"
      );
    })
  );
  $("stop").addEventListener("click", async () => {
    try {
      const r = await api("POST", "/api/stop", {});
      say(r.stopping ? "Stopping…" : "Nothing is running");
    } catch (e) {
      say("STOP failed: " + e.message, "error");
    }
    poll();
  });
  document.querySelectorAll("[data-model]").forEach((b) =>
    b.addEventListener("click", () => {
      state.model = b.dataset.model;
      update();
    })
  );
  $("reset").addEventListener("click", () => {
    state.model = null;
    resetClicks();
    say("Click two opposite corners of the door or drawer");
  });
  $("refresh").addEventListener("click", refresh);
  $("look").addEventListener("click", () => {
    state.looking = !state.looking;
    say(state.looking ? "Click where the robot should look" : "");
    update();
  });
  function setMode(mode) {
    state.mode = mode;
    $("mode-teach").setAttribute("aria-selected", mode === "teach" ? "true" : "false");
    $("mode-repeat").setAttribute("aria-selected", mode === "repeat" ? "true" : "false");
    $("teach-panel").hidden = mode !== "teach";
    $("repeat-panel").hidden = mode !== "repeat";
    resetClicks();
    say(
      mode === "teach"
        ? "Click two opposite corners of the door or drawer"
        : "Click the handle of a taught door"
    );
  }
  $("mode-teach").addEventListener("click", () => setMode("teach"));
  $("mode-repeat").addEventListener("click", () => setMode("repeat"));

  // status ------------------------------------------------------------------------------------
  let polling = null;
  async function poll() {
    if (polling) return;
    polling = setTimeout(async () => {
      polling = null;
      let s = null;
      try {
        s = await api("GET", "/api/status");
      } catch (e) {
        say("The service does not answer: " + e.message, "error");
        poll();
        return;
      }
      const wasBusy = state.busy;
      state.busy = s.busy;
      state.task = s.task;
      const t = s.task;
      const prog = $("progress");
      if (t) {
        document.body.dataset.task = t.id;
        document.body.dataset.taskState = t.state;
        $("task").textContent =
          t.action + " · " + t.state + (t.object ? " · " + t.object : "") +
          (t.opening !== null && t.opening !== undefined ? " · reached " + t.opening.toFixed(3) : "");
        prog.hidden = !(s.busy && t.progress !== null);
        if (t.progress !== null) prog.value = t.progress;
        if (s.busy || wasBusy || t.id !== state.lastTaskId) {
          say(t.message || t.state, t.state === "running" ? "" : t.state);
        }
        state.lastTaskId = t.id;
      }
      update();
      if (s.busy) {
        poll();
      } else if (wasBusy) {
        const message = t ? t.message : "";
        const cls = t ? t.state : "";
        await refresh(); // show the result
        say(message, cls);
        state.model = null;
        update();
      }
    }, 400);
  }

  setMode("teach");
  refresh().then(poll);
})();
