// Result downloads in the robot-stack export formats: `GET /v1/jobs/{id}/result?format=NAME` with
// the optional frame_id and top. The format list is the server's own (its OpenAPI enum).

import { fetchOk } from "./api.js";

const RESULT_PATH = "/v1/jobs/{job_id}/result";

/** The `format` enum of GET /v1/jobs/{job_id}/result in an OpenAPI document ($ref and anyOf followed). */
export function exportFormats(openapi) {
  const op = openapi && openapi.paths && openapi.paths[RESULT_PATH] && openapi.paths[RESULT_PATH].get;
  const param = ((op && op.parameters) || []).find((p) => p.name === "format" && p.in === "query");
  return param ? enumOf(param.schema || {}, openapi) : [];
}

function enumOf(schema, doc, depth = 0) {
  if (depth > 8) return [];
  if (schema.$ref) {
    const node = schema.$ref.replace(/^#\//, "").split("/").reduce((n, part) => (n ? n[part] : undefined), doc);
    return node ? enumOf(node, doc, depth + 1) : [];
  }
  if (Array.isArray(schema.enum)) return schema.enum.map(String);
  for (const key of ["anyOf", "oneOf", "allOf"]) {
    for (const sub of schema[key] || []) {
      const found = enumOf(sub, doc, depth + 1);
      if (found.length) return found;
    }
  }
  return [];
}

/** The file name of a Content-Disposition header (base name only), else `fallback`. */
export function filenameFrom(disposition, fallback) {
  const header = disposition || "";
  const star = /filename\*\s*=\s*UTF-8''([^;]+)/i.exec(header);
  const plain = /filename\s*=\s*(?:"((?:[^"\\]|\\.)*)"|([^;\s]+))/i.exec(header);
  let name = "";
  try {
    name = star ? decodeURIComponent(star[1].trim()) : plain ? (plain[1] ?? plain[2]) : "";
  } catch { name = plain ? (plain[1] ?? plain[2]) : ""; }
  name = name.replace(/\\/g, "/").split("/").pop().trim();
  return name && name !== "." && name !== ".." ? name : fallback;
}

/** Query string of an export: format, and frame_id / top when given. */
export function exportQuery({ format, frameId, top }) {
  const q = new URLSearchParams({ format });
  if (frameId) q.set("frame_id", frameId);
  if (top) q.set("top", String(top));
  return q.toString();
}

/** Save a Blob as a download named `name`. */
export function saveBlob(blob, name) {
  const url = URL.createObjectURL(blob);
  const a = document.createElement("a");
  a.href = url;
  a.download = name;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
}

/**
 * Download the job's result as an export (with the API key when the page has one).
 * @returns {Promise<{name: string, size: number}>} the file name given and its size in bytes
 */
export async function downloadExport(jobId, options, fallbackBase) {
  const resp = await fetchOk("GET", `/v1/jobs/${jobId}/result?${exportQuery(options)}`, { accept: "*/*" });
  const blob = await resp.blob();
  const name = filenameFrom(resp.headers.get("Content-Disposition"), `${fallbackBase}.${options.format}`);
  saveBlob(blob, name);
  return { name, size: blob.size };
}

/**
 * Wire the results card's export menu: fill the formats from the OpenAPI, less `json` (the
 * PlanResult: "Download result JSON" beside it; the server takes no export options with it), and
 * download on click. The menu stays hidden when the server offers no export format.
 * @param {object} openapi  the server's /openapi.json
 * @param {{jobId: () => string|null, baseName: () => string, onError: (err, context) => void}} hooks
 */
export function initExportMenu(openapi, { jobId, baseName, onError }) {
  const $ = (id) => document.getElementById(id);
  const formats = exportFormats(openapi).filter((f) => f !== "json");
  const select = $("export-format");
  select.replaceChildren(...formats.map((f) => new Option(f, f)));
  $("export").classList.toggle("hidden", !formats.length);
  $("download-export").addEventListener("click", async () => {
    const id = jobId();
    if (!id) return;
    const topRaw = $("export-top").value.trim();
    const options = {
      format: select.value,
      frameId: $("export-frame").value.trim(),
      top: topRaw === "" ? null : Math.max(1, Math.round(Number(topRaw))),
    };
    const button = $("download-export");
    button.disabled = true;
    try {
      const { name, size } = await downloadExport(id, options, `${baseName()}-grasps`);
      button.title = `Saved ${name} (${size.toLocaleString()} bytes)`;
    } catch (err) {
      onError(err, `Could not export the result as ${options.format}:`);
    } finally {
      button.disabled = !jobId();
    }
  });
}

/** Enable or disable the export download (a result is on screen, or not). */
export function setExportEnabled(on) {
  document.getElementById("download-export").disabled = !on;
}
