// Generates small LeRobot dataset fixtures (v2.0 image, v2.1 video, v3.0 video, v3.0 broken video)
// with independent tools: Parquet via arrow-rs compiled to wasm (parquet-wasm 0.8.0), PNG and
// MP4 via the ffmpeg CLI. Mirrors the layout / column names / types / metadata of real LeRobot
// datasets (see shared/data/LEROBOT_FORMAT.md and the real lerobot/pusht v3.0 sample).
// Writes datasets/<name>/... and expected.json, then verifies everything it wrote: every parquet is
// read back with parquet-wasm AND hyparquet, every mp4 is ffprobed (codec, frame count, pts) and
// fully decoded (pixel colours within tolerance), every PNG is decoded and compared exactly.
//
// Usage: ./generate.sh   (or: npm ci && node generate.mjs)

import fs from 'node:fs'
import os from 'node:os'
import path from 'node:path'
import { execFileSync } from 'node:child_process'
import { fileURLToPath } from 'node:url'
import * as arrow from 'apache-arrow'
import * as wasm from 'parquet-wasm'
import { parquetMetadata, parquetReadObjects } from 'hyparquet'
import { parquetHeader } from 'hyparquet/src/column.js'
import { compressors } from 'hyparquet-compressors'

const HERE = path.dirname(fileURLToPath(import.meta.url))
const OUT = path.join(HERE, 'datasets')
const TMP = fs.mkdtempSync(path.join(os.tmpdir(), 'lerobot-fixtures-'))
const FPS = 10
const W = 32
const H = 24
const PIXEL_TOLERANCE = 6 // max |decoded - expected| per channel for lossy (yuv420p) video
const log = (...a) => console.log(...a)

// ---------------------------------------------------------------- deterministic content
const BLUE = { 'observation.images.top': 200, 'observation.images.front': 200, 'observation.image': 200, 'observation.images.wrist': 60 }
const rgbOf = (key, e, f) => [40 * e + 20, 10 * f + 5, BLUE[key]]
const ACTION_DIM = 4
const STATE_DIM = 3
const actionOf = (e, f) => Array.from({ length: ACTION_DIM }, (_, d) => e + 0.25 * f + 0.125 * d)
const stateOf = (e, f) => Array.from({ length: STATE_DIM }, (_, d) => -e - 0.5 * f + d)
const rewardOf = (f) => f * 0.25
const f32 = Math.fround

const DATASETS = {
  v21_video: {
    version: 'v2.1', robot_type: 'so100', lengths: [6, 8, 5],
    tasks: ['Pick up the red cube.', 'Place the cube in the bin.'],
    // task_index per (episode, frame): episode 1 switches task mid-way (frames 0-3 task 0, 4-7 task 1)
    taskOf: (e, f) => (e === 0 ? 0 : e === 1 ? (f < 4 ? 0 : 1) : 1),
    cameras: { 'observation.images.top': { codec: 'h264' } },
  },
  v20_image: {
    version: 'v2.0', robot_type: 'unknown', lengths: [5, 7, 6],
    tasks: ['Push the T-shaped block onto the T-shaped target.'],
    taskOf: () => 0,
    image: 'observation.image',
  },
  v30_video: {
    version: 'v3.0', robot_type: 'so101_follower', lengths: [6, 9, 5, 8],
    tasks: ['Pick up the red cube.', 'Place the cube in the bin.'],
    // episode 3 switches task at frame 4
    taskOf: (e, f) => (e === 1 ? 1 : e === 3 ? (f < 4 ? 0 : 1) : 0),
    cameras: { 'observation.images.front': { codec: 'av1' }, 'observation.images.wrist': { codec: 'h264' } },
    files: [[0, 1], [2, 3]], // data file index -> episodes (same split for every camera's mp4)
    rowGroup: 7,
  },
}
const BROKEN_FRAMES = 9 // v30_broken: front file-001.mp4 keeps only 9 of its 13 frames

// Python-style float marker for JSON output (10.0 instead of 10)
class PyFloat { constructor(v) { this.v = v } }
const F = (v) => new PyFloat(v)

// Python float repr (shortest round-trip digits, python's exponent rules)
function pyFloatRepr(x) {
  if (!Number.isFinite(x)) throw new Error('non-finite float')
  if (x === 0) return Object.is(x, -0) ? '-0.0' : '0.0'
  const [mant, expS] = x.toExponential().split('e')
  const exp = Number(expS)
  const neg = mant.startsWith('-')
  const digits = mant.replace('-', '').replace('.', '')
  let s
  if (exp >= -5 && exp < 16) {
    if (exp >= 0) {
      const intPart = digits.length > exp + 1 ? digits.slice(0, exp + 1) : digits.padEnd(exp + 1, '0')
      const frac = digits.slice(exp + 1) || '0'
      s = `${intPart}.${frac}`
    } else {
      s = `0.${'0'.repeat(-exp - 1)}${digits}`
    }
    if (exp === -5) s = null // python switches to exponent below 1e-4
  }
  if (!s) {
    const m = digits.length > 1 ? `${digits[0]}.${digits.slice(1)}` : digits
    s = `${m}e${exp < 0 ? '-' : '+'}${String(Math.abs(exp)).padStart(2, '0')}`
  }
  return (neg ? '-' : '') + s
}

// json.dumps(obj, indent=indent, ensure_ascii=False) as Python writes it
function pyDumps(v, indent = null, level = 0) {
  const nl = indent === null ? '' : '\n' + ' '.repeat(indent * (level + 1))
  const end = indent === null ? '' : '\n' + ' '.repeat(indent * level)
  const sep = indent === null ? ', ' : ','
  if (v === null || v === undefined) return 'null'
  if (v instanceof PyFloat) return pyFloatRepr(v.v)
  if (typeof v === 'boolean') return v ? 'true' : 'false'
  if (typeof v === 'number') {
    if (!Number.isInteger(v)) throw new Error(`float ${v} not marked with F()`)
    return String(v)
  }
  if (typeof v === 'string') return JSON.stringify(v)
  if (Array.isArray(v)) {
    if (!v.length) return '[]'
    return '[' + v.map((x) => nl + pyDumps(x, indent, level + 1)).join(sep) + end + ']'
  }
  const ks = Object.keys(v)
  if (!ks.length) return '{}'
  return '{' + ks.map((k) => nl + JSON.stringify(k) + ': ' + pyDumps(v[k], indent, level + 1)).join(sep) + end + '}'
}

// ---------------------------------------------------------------- helpers
function run(cmd, args, opts = {}) {
  return execFileSync(cmd, args, { maxBuffer: 1 << 28, stdio: ['pipe', 'pipe', 'pipe'], ...opts })
}
function writeFile(rel, data) {
  const p = path.join(OUT, rel)
  fs.mkdirSync(path.dirname(p), { recursive: true })
  fs.writeFileSync(p, data)
  return p
}
const pad = (n, w) => String(n).padStart(w, '0')
const sum = (a) => a.reduce((x, y) => x + y, 0)

// raw rgb24 frames (solid colour) for (camera, episode, frame range)
function rawFrames(key, e, frames) {
  const buf = Buffer.alloc(frames.length * W * H * 3)
  frames.forEach((f, k) => {
    const [r, g, b] = rgbOf(key, e, f)
    for (let p = 0; p < W * H; p++) buf.set([r, g, b], (k * W * H + p) * 3)
  })
  return buf
}

// Encoder settings as lerobot's encode_video_frames (-g 2 -crf 30 -pix_fmt yuv420p); SVT-AV1
// refuses frames under 64x64, so AV1 uses libaom. -threads 1: bitstream independent of core count.
const ENCODERS = {
  h264: ['-c:v', 'libx264', '-crf', '30', '-g', '2', '-threads', '1'],
  av1: ['-c:v', 'libaom-av1', '-crf', '30', '-g', '2', '-cpu-used', '6', '-threads', '1'],
}
function encodeEpisode(key, codec, e, length, outPath) {
  const raw = path.join(TMP, `${key}-${e}.rgb`)
  fs.writeFileSync(raw, rawFrames(key, e, Array.from({ length }, (_, f) => f)))
  fs.mkdirSync(path.dirname(outPath), { recursive: true })
  run('ffmpeg', ['-hide_banner', '-loglevel', 'error', '-y', '-f', 'rawvideo', '-pix_fmt', 'rgb24', '-s', `${W}x${H}`, '-r', String(FPS), '-i', raw,
    ...ENCODERS[codec], '-pix_fmt', 'yuv420p', '-r', String(FPS), '-video_track_timescale', String(FPS * 1024), '-an', outPath])
}
// concatenate per-episode mp4s back to back (as lerobot's v2.1->v3.0 converter / v3 recorder do: remux, no re-encode)
function concatVideos(parts, outPath, maxFrames = null) {
  const list = path.join(TMP, `concat-${path.basename(path.dirname(path.dirname(outPath)))}-${path.basename(outPath)}.txt`)
  fs.writeFileSync(list, parts.map((p) => `file '${p}'\n`).join(''))
  fs.mkdirSync(path.dirname(outPath), { recursive: true })
  run('ffmpeg', ['-hide_banner', '-loglevel', 'error', '-y', '-f', 'concat', '-safe', '0', '-i', list, '-c', 'copy',
    ...(maxFrames ? ['-frames:v', String(maxFrames)] : []), '-video_track_timescale', String(FPS * 1024), outPath])
}
function pngFrames(e, length) {
  const raw = path.join(TMP, `png-${e}.rgb`)
  fs.writeFileSync(raw, rawFrames('observation.image', e, Array.from({ length }, (_, f) => f)))
  const dir = path.join(TMP, `png-${e}`)
  fs.mkdirSync(dir, { recursive: true })
  run('ffmpeg', ['-hide_banner', '-loglevel', 'error', '-y', '-f', 'rawvideo', '-pix_fmt', 'rgb24', '-s', `${W}x${H}`, '-i', raw,
    '-fflags', '+bitexact', '-flags', '+bitexact', '-vf', 'setsar=1', '-c:v', 'png', '-pix_fmt', 'rgb24', '-start_number', '0', path.join(dir, 'frame_%06d.png')])
  return Array.from({ length }, (_, f) => fs.readFileSync(path.join(dir, `frame_${pad(f, 6)}.png`)))
}

// ---------------------------------------------------------------- frames table
function episodeFrames(ds, name) {
  const rows = []
  let index = 0
  ds.lengths.forEach((len, e) => {
    for (let f = 0; f < len; f++) {
      rows.push({
        episode_index: e, frame_index: f, index: index++, timestamp: f32(f / FPS), task_index: ds.taskOf(e, f),
        'observation.state': stateOf(e, f), action: actionOf(e, f), 'next.reward': rewardOf(f), 'next.done': f === len - 1,
        'next.success': false,
      })
    }
  })
  for (const r of rows) {
    for (const v of [...r['observation.state'], ...r.action, r['next.reward']]) if (f32(v) !== v) throw new Error(`${name}: not float32-exact ${v}`)
  }
  return rows
}

// ---------------------------------------------------------------- arrow / parquet
const T = {
  i64: new arrow.Int64(), f32: new arrow.Float32(), f64: new arrow.Float64(), bool: new arrow.Bool(), str: new arrow.Utf8(), bin: new arrow.Binary(),
}
const listOf = (t) => new arrow.List(new arrow.Field('element', t, true))
const fixedListOf = (n, t) => new arrow.FixedSizeList(n, new arrow.Field('element', t, true))
const imageType = () => new arrow.Struct([new arrow.Field('bytes', T.bin, true), new arrow.Field('path', T.str, true)])

// HF `datasets` feature json (the `huggingface` key-value metadata), keyed by arrow type
function hfFeature(t, fixedLen) {
  if (t instanceof arrow.Struct) return { _type: 'Image' }
  if (t instanceof arrow.FixedSizeList) return { feature: hfFeature(t.children[0].type), length: t.listSize, _type: 'Sequence' }
  if (t instanceof arrow.List) return { feature: hfFeature(t.children[0].type), _type: 'Sequence' }
  const dtype = t instanceof arrow.Int64 ? 'int64' : t instanceof arrow.Float32 ? 'float32' : t instanceof arrow.Float64 ? 'float64'
    : t instanceof arrow.Bool ? 'bool' : t instanceof arrow.Utf8 ? 'string' : null
  if (!dtype) throw new Error(`no hf dtype for ${t}`)
  return { dtype, _type: 'Value' }
}

// cols: [{name, type, values}] ; values as JS (bigint for int64 is produced here)
function toArrowValue(t, v) {
  if (v === null) return null
  if (t instanceof arrow.Int64) return BigInt(v)
  if (t instanceof arrow.List || t instanceof arrow.FixedSizeList) return v.map((x) => toArrowValue(t.children[0].type, x))
  return v
}
function buildTable(cols, metadata = new Map()) {
  const n = cols[0].values.length
  const fields = cols.map((c) => new arrow.Field(c.name, c.type, true))
  const children = cols.map((c) => {
    if (c.values.length !== n) throw new Error(`${c.name}: length`)
    return arrow.vectorFromArray(c.values.map((v) => toArrowValue(c.type, v)), c.type).data[0]
  })
  const schema = new arrow.Schema(fields, metadata) // pyarrow also embeds schema metadata in ARROW:schema
  return new arrow.Table(schema, [new arrow.RecordBatch(schema, arrow.makeData({ type: new arrow.Struct(fields), length: n, nullCount: 0, children }))])
}

// lerobot's ParquetWriter / HF datasets: compression="snappy", use_dictionary=True
function writeParquet(rel, cols, { rowGroup = 1 << 20, kv }) {
  const table = buildTable(cols, new Map(Object.entries(kv ?? {})))
  let b = new wasm.WriterPropertiesBuilder()
    .setCompression(wasm.Compression.SNAPPY)
    .setWriterVersion(wasm.WriterVersion.V1) // DATA_PAGE (v1) pages, as parquet-cpp writes by default
    .setDictionaryEnabled(true)
    .setMaxRowGroupSize(rowGroup)
    .setStatisticsEnabled(wasm.EnabledStatistics.Chunk)
  if (kv) b = b.setKeyValueMetadata(new Map(Object.entries(kv)))
  const buf = wasm.writeParquet(wasm.Table.fromIPCStream(arrow.tableToIPC(table, 'stream')), b.build())
  writeFile(rel, buf)
  return buf
}
const hfKv = (cols) => ({ huggingface: pyDumps({ info: { features: Object.fromEntries(cols.map((c) => [c.name, hfFeature(c.type)])) } }) })

// ---------------------------------------------------------------- stats (as lerobot compute_episode_stats; float64 math)
function vecStats(vectors) {
  const n = vectors.length
  const D = vectors[0].length
  const col = (d) => vectors.map((v) => v[d])
  const mean = (d) => sum(col(d)) / n
  return {
    min: Array.from({ length: D }, (_, d) => Math.min(...col(d))),
    max: Array.from({ length: D }, (_, d) => Math.max(...col(d))),
    mean: Array.from({ length: D }, (_, d) => mean(d)),
    std: Array.from({ length: D }, (_, d) => { const m = mean(d); return Math.sqrt(sum(col(d).map((x) => (x - m) ** 2)) / n) }),
    count: [n],
  }
}
// stats of one feature over rows; kind: 'float' | 'int' | 'bool' | 'image'
function featureStats(rows, feat, kind, camKey) {
  if (kind === 'image') {
    // per channel, pixels normalised to 0..1, shape [3][1][1]; frames are solid so per-frame values suffice
    const s = vecStats(rows.map((r) => rgbOf(camKey, r.episode_index, r.frame_index).map((c) => c / 255)))
    const nest = (a) => a.map((x) => [[F(x)]])
    return { min: nest(s.min), max: nest(s.max), mean: nest(s.mean), std: nest(s.std), count: s.count }
  }
  if (kind === 'bool') {
    const s = vecStats(rows.map((r) => [r[feat] ? 1 : 0]))
    return { min: s.min.map((x) => x === 1), max: s.max.map((x) => x === 1), mean: s.mean.map(F), std: s.std.map(F), count: s.count }
  }
  const s = vecStats(rows.map((r) => (Array.isArray(r[feat]) ? r[feat] : [r[feat]])))
  const mm = kind === 'int' ? (x) => x : F
  return { min: s.min.map(mm), max: s.max.map(mm), mean: s.mean.map(F), std: s.std.map(F), count: s.count }
}

// ---------------------------------------------------------------- info.json features
const NUMERIC = [
  ['observation.state', { dtype: 'float32', shape: [STATE_DIM], names: ['x', 'y', 'z'] }, 'float', fixedListOf(STATE_DIM, T.f32)],
  ['action', { dtype: 'float32', shape: [ACTION_DIM], names: { motors: ['motor_0', 'motor_1', 'motor_2', 'gripper'] } }, 'float', fixedListOf(ACTION_DIM, T.f32)],
]
const BOOKKEEPING = [
  ['timestamp', { dtype: 'float32', shape: [1], names: null }, 'float', T.f32],
  ['frame_index', { dtype: 'int64', shape: [1], names: null }, 'int', T.i64],
  ['episode_index', { dtype: 'int64', shape: [1], names: null }, 'int', T.i64],
  ['index', { dtype: 'int64', shape: [1], names: null }, 'int', T.i64],
  ['task_index', { dtype: 'int64', shape: [1], names: null }, 'int', T.i64],
  ['next.reward', { dtype: 'float32', shape: [1], names: null }, 'float', T.f32],
  ['next.done', { dtype: 'bool', shape: [1], names: null }, 'bool', T.bool],
]
function videoFeature(codec, version) {
  const info = { 'video.height': H, 'video.width': W, 'video.codec': codec, 'video.pix_fmt': 'yuv420p', 'video.is_depth_map': false, 'video.fps': F(FPS), 'video.channels': 3, has_audio: false }
  return { dtype: 'video', shape: [H, W, 3], names: ['height', 'width', 'channels'], info }
}
// [name, info-entry, statsKind, arrowType|null(video), camKey?]
function featureList(ds) {
  const list = [...NUMERIC]
  if (ds.image) list.push([ds.image, { dtype: 'image', shape: [H, W, 3], names: ['height', 'width', 'channel'] }, 'image', imageType(), ds.image])
  for (const [key, cam] of Object.entries(ds.cameras ?? {})) list.push([key, videoFeature(cam.codec, ds.version), 'image', null, key])
  list.push(...BOOKKEEPING)
  if (ds.version === 'v2.0') list.push(['next.success', { dtype: 'bool', shape: [1], names: null }, 'bool', T.bool])
  return list
}
function infoFeatures(ds) {
  return Object.fromEntries(featureList(ds).map(([name, e]) => {
    const out = structuredClone(e)
    if (e.info) out.info['video.fps'] = F(FPS)
    if (ds.version === 'v3.0' && e.dtype !== 'video') out.fps = F(FPS)
    return [name, out]
  }))
}
function statsJson(ds, rows) {
  return Object.fromEntries(featureList(ds).map(([name, , kind, , cam]) => [name, featureStats(rows, name, kind, cam)]))
}
function dataColumns(ds, rows, images) {
  return featureList(ds).filter(([, , , t]) => t).map(([name, , , type]) => ({
    name, type, values: rows.map((r, i) => (type instanceof arrow.Struct ? images[i] : r[name])),
  }))
}

// ---------------------------------------------------------------- writers per version
function writeV2(name, ds) {
  const rows = episodeFrames(ds, name)
  const root = name
  const episodes = []
  const isV21 = ds.version === 'v2.1'
  const videoKeys = Object.keys(ds.cameras ?? {})
  const info = {
    codebase_version: ds.version, robot_type: ds.robot_type, total_episodes: ds.lengths.length, total_frames: rows.length, total_tasks: ds.tasks.length,
    total_videos: videoKeys.length * ds.lengths.length, total_chunks: 1, chunks_size: 1000, fps: FPS, splits: { train: `0:${ds.lengths.length}` },
    data_path: 'data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet',
    video_path: videoKeys.length ? 'videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4' : null,
    features: infoFeatures(ds),
  }
  writeFile(`${root}/meta/info.json`, pyDumps(info, 4))
  writeFile(`${root}/meta/tasks.jsonl`, ds.tasks.map((t, i) => pyDumps({ task_index: i, task: t }) + '\n').join(''))
  const epLines = []
  const epStats = []
  ds.lengths.forEach((len, e) => {
    const er = rows.filter((r) => r.episode_index === e)
    const taskIdx = [...new Set(er.map((r) => r.task_index))]
    epLines.push(pyDumps({ episode_index: e, tasks: taskIdx.map((t) => ds.tasks[t]), length: len }) + '\n')
    epStats.push(pyDumps({ episode_index: e, stats: statsJson(ds, er) }) + '\n')
    let images = null
    if (ds.image) {
      const pngs = pngFrames(e, len)
      // path: basename as HF embed_table_storage keeps it; null in the last episode (as for PIL-sourced images)
      images = pngs.map((b, f) => ({ bytes: b, path: e === ds.lengths.length - 1 ? null : `frame_${pad(f, 6)}.png` }))
    }
    const cols = dataColumns(ds, er, images)
    const rel = `data/chunk-000/episode_${pad(e, 6)}.parquet`
    writeParquet(`${root}/${rel}`, cols, { kv: hfKv(cols) })
    const videos = {}
    for (const [key, cam] of Object.entries(ds.cameras ?? {})) {
      const vrel = `videos/chunk-000/${key}/episode_${pad(e, 6)}.mp4`
      encodeEpisode(key, cam.codec, e, len, path.join(OUT, root, vrel))
      videos[key] = { file: vrel, from_timestamp: 0, to_timestamp: len / FPS, first_frame_in_file: 0 }
    }
    episodes.push({ episode_index: e, length: len, tasks: taskIdx.map((t) => ds.tasks[t]), data_file: rel, row_in_file: 0, dataset_from_index: er[0].index, dataset_to_index: er[0].index + len, videos })
  })
  writeFile(`${root}/meta/episodes.jsonl`, epLines.join(''))
  if (isV21) writeFile(`${root}/meta/episodes_stats.jsonl`, epStats.join(''))
  else writeFile(`${root}/meta/stats.json`, pyDumps(statsJson(ds, rows), 4))
  return { rows, episodes, info }
}

function writeV3(name, ds) {
  const rows = episodeFrames(ds, name)
  const root = name
  const videoKeys = Object.keys(ds.cameras)
  const info = {
    codebase_version: 'v3.0', robot_type: ds.robot_type, total_episodes: ds.lengths.length, total_frames: rows.length, total_tasks: ds.tasks.length,
    chunks_size: 1000, data_files_size_in_mb: 100, video_files_size_in_mb: 200, fps: FPS, splits: { train: `0:${ds.lengths.length}` },
    data_path: 'data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet',
    video_path: 'videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4',
    features: infoFeatures(ds),
  }
  writeFile(`${root}/meta/info.json`, pyDumps(info, 4))
  writeFile(`${root}/meta/stats.json`, pyDumps(statsJson(ds, rows), 4))
  // tasks.parquet as pandas writes it (task text is the pandas index -> __index_level_0__)
  const taskCols = [{ name: 'task_index', type: T.i64, values: ds.tasks.map((_, i) => i) }, { name: '__index_level_0__', type: T.str, values: ds.tasks }]
  const pandasMeta = { index_columns: ['__index_level_0__'], column_indexes: [{ name: null, field_name: null, pandas_type: 'unicode', numpy_type: 'object', metadata: { encoding: 'UTF-8' } }], columns: [{ name: 'task_index', field_name: 'task_index', pandas_type: 'int64', numpy_type: 'int64', metadata: null }, { name: null, field_name: '__index_level_0__', pandas_type: 'unicode', numpy_type: 'object', metadata: null }], creator: { library: 'pyarrow', version: '19.0.1' }, pandas_version: '2.2.3' }
  writeParquet(`${root}/meta/tasks.parquet`, taskCols, { kv: { pandas: pyDumps(pandasMeta) } })

  const episodes = []
  ds.files.forEach((eps, fileIdx) => {
    const fr = rows.filter((r) => eps.includes(r.episode_index))
    const cols = dataColumns(ds, fr, null)
    const rel = `data/chunk-000/file-${pad(fileIdx, 3)}.parquet`
    writeParquet(`${root}/${rel}`, cols, { kv: hfKv(cols), rowGroup: ds.rowGroup })
    const ts = Object.fromEntries(videoKeys.map((k) => [k, 0]))
    for (const [key, cam] of Object.entries(ds.cameras)) {
      const parts = eps.map((e) => { const p = path.join(TMP, `${name}-${key}-ep${e}.mp4`); encodeEpisode(key, cam.codec, e, ds.lengths[e], p); return p })
      concatVideos(parts, path.join(OUT, root, `videos/${key}/chunk-000/file-${pad(fileIdx, 3)}.mp4`))
    }
    let rowInFile = 0
    let frameInFile = 0
    for (const e of eps) {
      const len = ds.lengths[e]
      const er = rows.filter((r) => r.episode_index === e)
      const videos = {}
      for (const key of videoKeys) {
        const from = ts[key]
        const to = from + len / FPS // lerobot: to = from + episode duration; accumulates as double
        ts[key] = to
        videos[key] = { file: `videos/${key}/chunk-000/file-${pad(fileIdx, 3)}.mp4`, chunk_index: 0, file_index: fileIdx, from_timestamp: from, to_timestamp: to, first_frame_in_file: frameInFile }
      }
      const taskIdx = [...new Set(er.map((r) => r.task_index))]
      episodes.push({ episode_index: e, length: len, tasks: taskIdx.map((t) => ds.tasks[t]), data_file: rel, data_chunk_index: 0, data_file_index: fileIdx, row_in_file: rowInFile, dataset_from_index: er[0].index, dataset_to_index: er[0].index + len, videos, stats: statsJson(ds, er) })
      rowInFile += len
      frameInFile += len
    }
  })

  // meta/episodes/chunk-000/file-000.parquet, one row group per episode as lerobot writes it
  const u = (x) => (x instanceof PyFloat ? x.v : Array.isArray(x) ? x.map(u) : x)
  const ecols = [
    { name: 'episode_index', type: T.i64, values: episodes.map((e) => e.episode_index) },
    { name: 'data/chunk_index', type: T.i64, values: episodes.map((e) => e.data_chunk_index) },
    { name: 'data/file_index', type: T.i64, values: episodes.map((e) => e.data_file_index) },
    { name: 'dataset_from_index', type: T.i64, values: episodes.map((e) => e.dataset_from_index) },
    { name: 'dataset_to_index', type: T.i64, values: episodes.map((e) => e.dataset_to_index) },
  ]
  for (const key of videoKeys) {
    ecols.push({ name: `videos/${key}/chunk_index`, type: T.i64, values: episodes.map((e) => e.videos[key].chunk_index) })
    ecols.push({ name: `videos/${key}/file_index`, type: T.i64, values: episodes.map((e) => e.videos[key].file_index) })
    ecols.push({ name: `videos/${key}/from_timestamp`, type: T.f64, values: episodes.map((e) => e.videos[key].from_timestamp) })
    ecols.push({ name: `videos/${key}/to_timestamp`, type: T.f64, values: episodes.map((e) => e.videos[key].to_timestamp) })
  }
  ecols.push({ name: 'tasks', type: listOf(T.str), values: episodes.map((e) => e.tasks) })
  ecols.push({ name: 'length', type: T.i64, values: episodes.map((e) => e.length) })
  for (const [feat, , kind] of featureList(ds)) {
    for (const s of ['min', 'max', 'mean', 'std', 'count']) {
      let t
      if (s === 'count') t = listOf(T.i64)
      else if (kind === 'image') t = listOf(listOf(listOf(T.f64)))
      else if ((s === 'min' || s === 'max') && kind === 'bool') t = listOf(T.bool)
      else if ((s === 'min' || s === 'max') && kind === 'int') t = listOf(T.i64)
      else t = listOf(T.f64)
      ecols.push({ name: `stats/${feat}/${s}`, type: t, values: episodes.map((e) => u(e.stats[feat][s])) })
    }
  }
  ecols.push({ name: 'meta/episodes/chunk_index', type: T.i64, values: episodes.map(() => 0) })
  ecols.push({ name: 'meta/episodes/file_index', type: T.i64, values: episodes.map(() => 0) })
  writeParquet(`${root}/meta/episodes/chunk-000/file-000.parquet`, ecols, { kv: hfKv(ecols), rowGroup: 1 })
  for (const e of episodes) delete e.stats
  return { rows, episodes, info }
}

// ---------------------------------------------------------------- verification
function toJson(v) {
  if (v === null || v === undefined) return null
  if (typeof v === 'bigint') return Number(v)
  if (v instanceof Uint8Array) return 'hex:' + Buffer.from(v).toString('hex')
  if (typeof v === 'number' || typeof v === 'boolean' || typeof v === 'string') return v
  if (Array.isArray(v)) return v.map(toJson)
  if (v instanceof arrow.Vector) return Array.from({ length: v.length }, (_, k) => toJson(v.get(k)))
  if (ArrayBuffer.isView(v)) return Array.from(v, toJson)
  if (typeof v.toJSON === 'function') v = v.toJSON()
  if (typeof v === 'object') return Object.fromEntries(Object.entries(v).map(([k, x]) => [k, toJson(x)]))
  throw new Error(`unhandled value ${v}`)
}
function assertEqual(a, b, what) {
  const sa = JSON.stringify(a)
  const sb = JSON.stringify(b)
  if (sa !== sb) throw new Error(`${what}: mismatch\n${sa.slice(0, 600)}\nvs\n${sb.slice(0, 600)}`)
}
// read back with both readers; returns {rowsHy, schema summary}
async function readParquet(rel) {
  const buf = fs.readFileSync(path.join(OUT, rel))
  const ab = buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength)
  const hy = (await parquetReadObjects({ file: ab, compressors, utf8: false })).map((r) => toJson(r))
  const t = arrow.tableFromIPC(wasm.readParquet(buf).intoIPCStream())
  const names = t.schema.fields.map((f) => f.name)
  const wa = Array.from({ length: t.numRows }, (_, i) => Object.fromEntries(names.map((n) => [n, toJson(t.getChild(n).get(i))])))
  assertEqual(wa, hy, `${rel}: parquet-wasm vs hyparquet`)
  return { rows: hy, meta: inspect(ab) }
}
function inspect(ab) {
  const md = parquetMetadata(ab)
  const view = new DataView(ab)
  const pageTypes = new Set()
  const encodings = new Set()
  const codecs = new Set()
  for (const rg of md.row_groups) {
    for (const cc of rg.columns) {
      const m = cc.meta_data
      codecs.add(m.codec)
      const start = Number(m.dictionary_page_offset ?? m.data_page_offset)
      const end = start + Number(m.total_compressed_size)
      const reader = { view, offset: start }
      while (reader.offset < end) {
        const h = parquetHeader(reader)
        pageTypes.add(h.type)
        const d = h.data_page_header ?? h.data_page_header_v2 ?? h.dictionary_page_header
        encodings.add(d.encoding)
        if (h.data_page_header) { encodings.add(h.data_page_header.definition_level_encoding); encodings.add(h.data_page_header.repetition_level_encoding) }
        reader.offset += h.compressed_page_size
      }
    }
  }
  const schema = md.schema.slice(1).map((s) => `${s.repetition_type} ${s.type ?? 'group'}${s.logical_type ? ' ' + s.logical_type.type : s.converted_type ? ' ' + s.converted_type : ''} ${s.name}`)
  return {
    created_by: md.created_by, format_version: md.version, num_rows: Number(md.num_rows), row_groups: md.row_groups.map((rg) => Number(rg.num_rows)),
    codecs: [...codecs].sort(), page_types: [...pageTypes].sort(), encodings: [...encodings].sort(),
    key_value_metadata: (md.key_value_metadata ?? []).map((kv) => kv.key), schema,
  }
}
function ffprobe(file) {
  const j = JSON.parse(run('ffprobe', ['-v', 'error', '-select_streams', 'v:0', '-show_entries', 'stream=codec_name,pix_fmt,width,height,nb_frames,time_base,r_frame_rate,avg_frame_rate',
    '-show_entries', 'frame=pts,pts_time,pict_type,key_frame', '-of', 'json', file]).toString())
  const s = j.streams[0]
  return { codec: s.codec_name, pix_fmt: s.pix_fmt, width: s.width, height: s.height, nb_frames: Number(s.nb_frames), time_base: s.time_base, r_frame_rate: s.r_frame_rate, frames: j.frames }
}
function decodeFrames(file) {
  const d = run('ffmpeg', ['-v', 'error', '-i', file, '-f', 'rawvideo', '-pix_fmt', 'rgb24', '-'])
  const n = W * H * 3
  return Array.from({ length: d.length / n }, (_, k) => d.subarray(k * n, (k + 1) * n))
}
function maxErr(frame, rgb) {
  let m = 0
  for (let p = 0; p < frame.length; p += 3) for (let c = 0; c < 3; c++) m = Math.max(m, Math.abs(frame[p + c] - rgb[c]))
  return m
}

function expectedDataRow(ds, r, image) {
  const out = {}
  for (const [name, , , type] of featureList(ds)) {
    if (!type) continue
    out[name] = type instanceof arrow.Struct ? toJson(image) : r[name]
  }
  return out
}

async function verifyDataset(name, ds, res, brokenFront = null) {
  const videoReport = {}
  const fileReport = {}
  // parquet data files
  const byFile = {}
  for (const ep of res.episodes) (byFile[ep.data_file] ??= []).push(ep)
  for (const [rel, eps] of Object.entries(byFile)) {
    const { rows, meta } = await readParquet(`${name}/${rel}`)
    const want = eps.flatMap((ep) => res.rows.filter((r) => r.episode_index === ep.episode_index))
    if (rows.length !== want.length) throw new Error(`${rel}: ${rows.length} rows`)
    rows.forEach((got, i) => {
      const r = want[i]
      let image = null
      if (ds.image) {
        image = got[ds.image]
        const png = Buffer.from(image.bytes.slice(4), 'hex')
        if (png.toString('latin1', 1, 4) !== 'PNG' || png[24] !== 8 || png[25] !== 2) throw new Error(`${rel}: row ${i} not an 8-bit RGB PNG`)
        const tmp = path.join(TMP, 'check.png')
        fs.writeFileSync(tmp, png)
        const [px] = decodeFrames(tmp)
        if (maxErr(px, rgbOf(ds.image, r.episode_index, r.frame_index)) !== 0) throw new Error(`${rel}: PNG pixels wrong at row ${i}`)
        const wantPath = r.episode_index === ds.lengths.length - 1 ? null : `frame_${pad(r.frame_index, 6)}.png`
        if (image.path !== wantPath) throw new Error(`${rel}: path ${image.path}`)
      }
      assertEqual(got, expectedDataRow(ds, r, image), `${rel} row ${i}`)
    })
    fileReport[rel] = meta
  }
  for (const rel of ['meta/tasks.parquet', 'meta/episodes/chunk-000/file-000.parquet']) {
    if (!fs.existsSync(path.join(OUT, name, rel))) continue
    const { rows, meta } = await readParquet(`${name}/${rel}`)
    if (rel.includes('tasks')) assertEqual(rows, ds.tasks.map((t, i) => ({ task_index: i, __index_level_0__: t })), rel)
    else {
      rows.forEach((row, i) => {
        const ep = res.episodes[i]
        const want = { episode_index: ep.episode_index, 'data/chunk_index': 0, 'data/file_index': ep.data_file_index, dataset_from_index: ep.dataset_from_index, dataset_to_index: ep.dataset_to_index, tasks: ep.tasks, length: ep.length }
        for (const [k, v] of Object.entries(ep.videos)) Object.assign(want, { [`videos/${k}/chunk_index`]: 0, [`videos/${k}/file_index`]: v.file_index, [`videos/${k}/from_timestamp`]: v.from_timestamp, [`videos/${k}/to_timestamp`]: v.to_timestamp })
        for (const [k, v] of Object.entries(want)) assertEqual(row[k], v, `${rel} row ${i} ${k}`)
        if (row['stats/action/count'][0] !== ep.length || row['stats/observation.images.front/mean'].length !== 3) throw new Error(`${rel}: stats`)
      })
    }
    fileReport[rel] = meta
  }
  // videos
  const byVideo = {}
  for (const ep of res.episodes) for (const [key, v] of Object.entries(ep.videos)) (byVideo[v.file] ??= { key, eps: [] }).eps.push([ep, v])
  for (const [rel, { key, eps }] of Object.entries(byVideo)) {
    const file = path.join(OUT, name, rel)
    const p = ffprobe(file)
    const wantCodec = ds.cameras[key].codec
    const need = sum(eps.map(([ep]) => ep.length))
    const wantFrames = brokenFront && rel === brokenFront ? BROKEN_FRAMES : need
    if (p.codec !== wantCodec || p.pix_fmt !== 'yuv420p' || p.width !== W || p.height !== H) throw new Error(`${rel}: ${JSON.stringify(p)}`)
    if (p.frames.length !== wantFrames || p.nb_frames !== wantFrames) throw new Error(`${rel}: ${p.frames.length} frames, want ${wantFrames}`)
    p.frames.forEach((fr, k) => { if (Number(fr.pts_time) !== Number((k / FPS).toFixed(6))) throw new Error(`${rel}: frame ${k} pts_time ${fr.pts_time}`) })
    const frames = decodeFrames(file)
    if (frames.length !== wantFrames) throw new Error(`${rel}: decoded ${frames.length}`)
    let worst = 0
    for (const [ep, v] of eps) {
      for (let f = 0; f < ep.length; f++) {
        const k = v.first_frame_in_file + f
        if (Math.abs(v.from_timestamp + f / FPS - k / FPS) > 1e-9) throw new Error(`${rel}: timestamp mapping`)
        if (k >= frames.length) continue // broken file: frame missing
        const err = maxErr(frames[k], rgbOf(key, ep.episode_index, f))
        if (err > PIXEL_TOLERANCE) throw new Error(`${rel}: frame ${k} error ${err}`)
        worst = Math.max(worst, err)
      }
    }
    videoReport[rel] = {
      codec: p.codec, pix_fmt: p.pix_fmt, width: p.width, height: p.height, time_base: p.time_base, r_frame_rate: p.r_frame_rate, frames: p.frames.length,
      frames_needed_by_episodes: need, pts: p.frames.map((f) => f.pts), pts_time: p.frames.map((f) => Number(f.pts_time)), key_frames: p.frames.map((f) => f.key_frame),
      max_pixel_error: worst, bytes: fs.statSync(file).size,
    }
  }
  return { videoReport, fileReport }
}

// ---------------------------------------------------------------- expected.json
function expectedFor(name, ds, res, reports, extra = {}) {
  const cams = [...Object.keys(ds.cameras ?? {}), ...(ds.image ? [ds.image] : [])]
  return {
    path: `datasets/${name}`,
    codebase_version: ds.version,
    fps: FPS,
    robot_type: ds.robot_type,
    total_episodes: ds.lengths.length,
    total_frames: res.rows.length,
    total_tasks: ds.tasks.length,
    tasks: ds.tasks,
    ...extra,
    cameras: Object.fromEntries(cams.map((k) => [k, { kind: ds.image ? 'image(png in parquet)' : 'video', codec: ds.cameras?.[k]?.codec ?? 'png', width: W, height: H, blue: BLUE[k] }])),
    episodes: res.episodes.map((ep) => {
      const er = res.rows.filter((r) => r.episode_index === ep.episode_index)
      return {
        ...ep,
        frames: {
          frame_index: er.map((r) => r.frame_index), index: er.map((r) => r.index), timestamp: er.map((r) => r.timestamp), task_index: er.map((r) => r.task_index),
          'observation.state': er.map((r) => r['observation.state']), action: er.map((r) => r.action), 'next.reward': er.map((r) => r['next.reward']), 'next.done': er.map((r) => r['next.done']),
          ...(ds.version === 'v2.0' ? { 'next.success': er.map((r) => r['next.success']) } : {}),
          rgb: Object.fromEntries(cams.map((k) => [k, er.map((r) => rgbOf(k, r.episode_index, r.frame_index))])),
        },
      }
    }),
    parquet_files: reports.fileReport,
    video_files: reports.videoReport,
  }
}
// compact pretty printer: arrays of scalars / arrays of scalar arrays on one line
function pretty(v, ind = '') {
  const scalar = (x) => x === null || typeof x !== 'object'
  if (scalar(v)) return JSON.stringify(v)
  if (Array.isArray(v) && v.every((x) => scalar(x) || (Array.isArray(x) && x.every(scalar)))) return JSON.stringify(v)
  const n = ind + '  '
  if (Array.isArray(v)) return '[\n' + v.map((x) => n + pretty(x, n)).join(',\n') + '\n' + ind + ']'
  return '{\n' + Object.entries(v).map(([k, x]) => n + JSON.stringify(k) + ': ' + pretty(x, n)).join(',\n') + '\n' + ind + '}'
}

// ---------------------------------------------------------------- main
async function main() {
  fs.rmSync(OUT, { recursive: true, force: true })
  fs.mkdirSync(OUT, { recursive: true })
  const expected = {
    description: 'LeRobot dataset fixtures written by parquet-wasm 0.8.0 (arrow-rs) + ffmpeg CLI; see README.md. Values below are exact unless noted.',
    formulas: {
      'action[d]': 'episode_index + 0.25*frame_index + 0.125*d (d=0..3), float32-exact',
      'observation.state[d]': '-episode_index - 0.5*frame_index + d (d=0..2), float32-exact',
      timestamp: 'float32(frame_index / fps)',
      index: 'global row number, contiguous over episodes in episode order',
      'next.reward': '0.25*frame_index (float32-exact)',
      'next.done': 'frame_index == length-1',
      'next.success': 'false (v20_image only)',
      rgb: 'every frame is one solid colour: R = 40*episode_index + 20, G = 10*frame_index + 5, B = 200 (top/front/observation.image) or 60 (wrist)',
      video_time: 'frame f of episode e is at from_timestamp(e) + f/fps in its mp4; mp4 frame k has pts_time exactly k/fps (time_base 1/10240, pts = 1024*k)',
      stats: 'meta stats computed in float64 from the exact values (image stats from the intended RGB, /255, per channel, shape [3][1][1]); not bit-identical to numpy float32 math',
    },
    pixel_tolerance: { video: PIXEL_TOLERANCE, png: 0, note: 'decode with ffmpeg/swscale defaults (BT.601 limited range, no colour tags in the stream)' },
    datasets: {},
  }
  for (const [name, ds] of Object.entries(DATASETS)) {
    log(`== ${name}`)
    const res = ds.version === 'v3.0' ? writeV3(name, ds) : writeV2(name, ds)
    const reports = await verifyDataset(name, ds, res)
    expected.datasets[name] = expectedFor(name, ds, res, reports)
    if (name === 'v30_video') {
      // v30_broken: same dataset, but front file-001.mp4 keeps only its first BROKEN_FRAMES frames
      log('== v30_broken')
      fs.cpSync(path.join(OUT, 'v30_video'), path.join(OUT, 'v30_broken'), { recursive: true })
      const key = 'observation.images.front'
      const rel = `videos/${key}/chunk-000/file-001.mp4`
      const eps = ds.files[1]
      const parts = eps.map((e) => path.join(TMP, `${name}-${key}-ep${e}.mp4`))
      concatVideos(parts, path.join(OUT, 'v30_broken', rel), BROKEN_FRAMES)
      const bds = { ...ds }
      const breports = await verifyDataset('v30_broken', bds, res, rel)
      const ep3 = res.episodes.find((e) => e.episode_index === eps[1])
      expected.datasets.v30_broken = expectedFor('v30_broken', bds, res, breports, {
        broken: {
          video: rel, frames_in_file: BROKEN_FRAMES, frames_needed: sum(eps.map((e) => ds.lengths[e])), episode_index: ep3.episode_index,
          episode_frames_available: BROKEN_FRAMES - ep3.videos[key].first_frame_in_file, episode_length: ep3.length,
          expected_error: `video shorter than the episode: episode ${ep3.episode_index} needs ${key} up to t=${ep3.videos[key].to_timestamp} s in ${rel}, which holds ${BROKEN_FRAMES} frames (${BROKEN_FRAMES / FPS} s)`,
          note: 'everything else (meta, parquet, wrist videos, front file-000) is identical to v30_video',
        },
      })
    }
  }
  fs.writeFileSync(path.join(HERE, 'expected.json'), pretty(expected) + '\n')
  log('ok')
}

try {
  await main()
} finally {
  fs.rmSync(TMP, { recursive: true, force: true })
}
