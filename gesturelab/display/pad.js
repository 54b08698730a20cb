// Pointer capture for gesturelab's pen pad.
//
// This element lies over the ipycanvas that shows the ink. It listens to
// pointer events (with getCoalescedEvents, so a fast pen keeps every sample
// the browser measured) and sends each sample to Python as
// [x_px, y_px, t_ms, pressure, tilt_x_deg, tilt_y_deg], with t_ms the
// event's own timeStamp on the page's clock (performance.timeOrigin based).

function sampleOf(ev, el, widthPx, heightPx) {
  const rect = el.getBoundingClientRect();
  // Scale from CSS pixels to pad pixels, in case the page zooms the pad.
  const sx = rect.width > 0 ? widthPx / rect.width : 1;
  const sy = rect.height > 0 ? heightPx / rect.height : 1;
  return [
    (ev.clientX - rect.left) * sx,
    (ev.clientY - rect.top) * sy,
    ev.timeStamp,
    ev.pressure,
    ev.tiltX || 0,
    ev.tiltY || 0,
  ];
}

function render({ model, el }) {
  el.classList.add("gesturelab-pad-overlay");
  const resize = () => {
    el.style.width = `${model.get("width_px")}px`;
    el.style.height = `${model.get("height_px")}px`;
  };
  resize();
  model.on("change:width_px", resize);
  model.on("change:height_px", resize);

  let active = null;
  let lastUpMs = null;
  let endTimer = null;
  const sample = (ev) => sampleOf(ev, el, model.get("width_px"), model.get("height_px"));

  const onDown = (ev) => {
    if (active !== null) return;
    if (ev.pointerType === "mouse" && ev.button !== 0) return;
    ev.preventDefault();
    if (endTimer !== null) {
      clearTimeout(endTimer);
      endTimer = null;
    }
    active = ev.pointerId;
    try {
      el.setPointerCapture(ev.pointerId);
    } catch (_err) {
      // Synthetic events may have no capturable pointer; capture is a nicety.
    }
    model.send({
      kind: "down",
      pointer_type: ev.pointerType,
      time_origin_ms: performance.timeOrigin,
      points: [sample(ev)],
    });
  };

  const onMove = (ev) => {
    if (ev.pointerId !== active) return;
    ev.preventDefault();
    let events = ev.getCoalescedEvents ? ev.getCoalescedEvents() : [];
    if (!events || events.length === 0) events = [ev];
    model.send({ kind: "move", points: events.map(sample) });
  };

  const onUp = (ev) => {
    if (ev.pointerId !== active) return;
    ev.preventDefault();
    active = null;
    lastUpMs = ev.timeStamp;
    const gap = model.get("letter_gap_ms");
    const cancelled = ev.type === "pointercancel";
    model.send({ kind: "up", points: [sample(ev)], cancelled, end: gap <= 0 });
    if (gap > 0) {
      endTimer = setTimeout(() => {
        endTimer = null;
        model.send({ kind: "end", up_ms: lastUpMs });
      }, gap);
    }
  };

  // Python answers a finished letter with "shown" once it has sent the new
  // motion to the avatar; the next animation frame is the first one that can
  // show it, so that is where pen-up latency is read.
  const onCustom = (msg) => {
    if (!msg || msg.kind !== "shown") return;
    const received = performance.now();
    requestAnimationFrame(() => {
      const now = performance.now();
      const latency = now - msg.up_ms;
      const log = (window.__gesturelab_latency_ms = window.__gesturelab_latency_ms || []);
      log.push({
        seq: msg.seq,
        up_ms: msg.up_ms,
        received_ms: received,
        frame_ms: now,
        latency_ms: latency,
      });
      model.send({ kind: "latency", seq: msg.seq, up_ms: msg.up_ms, frame_ms: now });
    });
  };

  el.addEventListener("pointerdown", onDown);
  el.addEventListener("pointermove", onMove);
  el.addEventListener("pointerup", onUp);
  el.addEventListener("pointercancel", onUp);
  model.on("msg:custom", onCustom);
  // ipycanvas keeps no drawing for a view made later (Voila renders after
  // the notebook ran; a second view of the same pad): ask for a redraw.
  model.send({ kind: "ready" });
  return () => {
    el.removeEventListener("pointerdown", onDown);
    el.removeEventListener("pointermove", onMove);
    el.removeEventListener("pointerup", onUp);
    el.removeEventListener("pointercancel", onUp);
    model.off("msg:custom", onCustom);
    if (endTimer !== null) clearTimeout(endTimer);
  };
}

export default { render };
