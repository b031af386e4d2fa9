// The camera the user states: a horizontal field of view (degrees) or a focal length fx (pixels of the image
// as sent). Empty means the service's assumption (60°). A value is checked here, so a bad one never reaches
// the service: a positive finite decimal number, a field of view below 180°.
export const DEFAULT_FOV = 60;
const NUMBER = /^\+?(\d+\.?\d*|\.\d+)(e[+-]?\d+)?$/i;
const WHAT = { fov: ['field of view', 'degrees'], fx: ['focal length fx', 'pixels'] };

/** `{given, kind, value, params}` for a valid entry, `{error}` (one line) otherwise. */
export function parseCamera(kind, text) {
  const s = String(text ?? '').trim();
  if (!(kind in WHAT)) return { error: `camera: unknown kind ${kind}` };
  if (s === '') return { given: false, kind, value: null, params: {} };
  const [what, unit] = WHAT[kind];
  const v = NUMBER.test(s) ? Number(s) : NaN;
  if (!Number.isFinite(v) || v <= 0) return { error: `${what}: enter a positive number of ${unit}, not “${s}”` };
  if (kind === 'fov' && v >= 180) return { error: `${what}: must be below 180°, not ${s}` };
  return { given: true, kind, value: v, params: { [kind]: v } };
}

const num = (v) => String(+v.toFixed(2));

/** What the page tells the user: "camera: 60° assumed", "camera: 70° given", "camera: fx 585 px given". */
export function cameraText(cam, scale = 1) {
  if (!cam || !cam.given) return `camera: ${DEFAULT_FOV}° assumed`;
  if (cam.kind === 'fov') return `camera: ${num(cam.value)}° given`;
  const sent = scale !== 1 ? ` (${num(cam.value * scale)} px at the streamed frame size)` : '';
  return `camera: fx ${num(cam.value)} px given${sent}`;
}

/** The parameters for a frame resized by `scale` from the image the user's fx refers to (a fov is unchanged). */
export function scaledParams(cam, scale) {
  if (!cam.given || cam.kind !== 'fx') return { ...cam.params };
  return { fx: +(cam.value * scale).toFixed(4) };
}

/** `[fx, fy, cx, cy]` of a `w × h` image (centred principal point), as the service's `Camera.K` computes. */
export function intrinsics(cam, w, h, scale = 1) {
  const f = cam.given && cam.kind === 'fx' ? cam.value * scale
    : (w / 2) / Math.tan(((cam.given ? cam.value : DEFAULT_FOV) * Math.PI) / 360);
  return [f, f, (w - 1) / 2, (h - 1) / 2];
}
