// Generates Parquet fixtures for vlaforget's C++ Parquet reader with an
// independent writer: arrow-rs (parquet crate) compiled to wasm (parquet-wasm).
// Writes files/*.parquet and files/expected.json. Deterministic: run twice,
// same bytes. Every written file is read back with parquet-wasm AND hyparquet
// (pure-JS reader) and compared to the expected values; page headers are walked
// to record the page types / encodings / codecs actually present.
//
// Usage: npm ci && node generate.mjs

import fs from 'node:fs'
import path from 'node:path'
import { fileURLToPath } from 'node:url'
import * as arrow from 'apache-arrow'
import * as wasm from 'parquet-wasm'
import { parquetMetadata, parquetReadObjects } from 'hyparquet'
import { parquetHeader } from 'hyparquet/src/column.js'
import { compressors } from 'hyparquet-compressors'

const HERE = path.dirname(fileURLToPath(import.meta.url))
const OUT = path.join(HERE, 'files')
const NROWS = 150
const ROW_GROUP_ROWS = 64 // -> row groups of 64, 64, 22 rows
const DATA_PAGE_BYTES = 256 // small pages -> several data pages per column chunk
const WRITE_BATCH = 16 // arrow-rs checks the page size limit every WRITE_BATCH values

// ---------------------------------------------------------------- values
const hex = (u8) => 'hex:' + Buffer.from(u8).toString('hex')
const bytes = (...xs) => Uint8Array.from(xs)
const WORDS = ['alpha', 'beta', '', 'gamma', 'délta', '日本語', 'epsilon', 'zeta', 'eta', 'theta']

// Each column: arrow type, nullable, gen(i) -> JS value fed to the arrow builder
// (null = null), json(v) -> the value as written in expected.json.
const f32 = new arrow.Float32()
const utf8 = new arrow.Utf8()
const COLUMNS = [
  { name: 'id', type: new arrow.Int32(), nullable: false, gen: (i) => i },
  { name: 'i32_opt', type: new arrow.Int32(), nullable: true, gen: (i) => (i % 7 === 3 ? null : ((i * 37) % 101) - 50) },
  { name: 'i64', type: new arrow.Int64(), nullable: false, gen: (i) => BigInt(i - 100) * 8589934592n + BigInt(i) },
  { name: 'i64_opt', type: new arrow.Int64(), nullable: true, gen: (i) => (i % 5 === 3 ? null : BigInt(i % 10) * 1000000000000n - 7n) },
  { name: 'f32', type: f32, nullable: false, gen: (i) => ((i % 40) - 20) * 0.25 },
  { name: 'f32_opt', type: f32, nullable: true, gen: (i) => (i % 6 === 1 ? null : i * 1.5 - 100.75) },
  { name: 'f64', type: new arrow.Float64(), nullable: false, gen: (i) => i * 1048576.125 - 3.5 },
  { name: 'f64_opt', type: new arrow.Float64(), nullable: true, gen: (i) => (i % 9 === 4 ? null : -i * 0.0625) },
  { name: 'bool', type: new arrow.Bool(), nullable: false, gen: (i) => i % 3 === 0 },
  { name: 'bool_opt', type: new arrow.Bool(), nullable: true, gen: (i) => (i % 4 === 2 ? null : i % 2 === 0) },
  { name: 'str', type: utf8, nullable: false, gen: (i) => WORDS[i % WORDS.length] },
  { name: 'str_opt', type: utf8, nullable: true, gen: (i) => (i % 8 === 5 ? null : `row-${i}-${'x'.repeat(i % 6)}`) },
  { name: 'bin', type: new arrow.Binary(), nullable: false, gen: (i) => Uint8Array.from({ length: i % 5 }, (_, k) => (i * 7 + k * 31) & 255) },
  { name: 'bin_opt', type: new arrow.Binary(), nullable: true, gen: (i) => (i % 10 === 0 ? null : bytes(0, 255, i & 255, (i >> 8) & 255)) },
  { name: 'fsb4', type: new arrow.FixedSizeBinary(4), nullable: false, gen: (i) => bytes(i & 255, 0xab, (i * 3) & 255, 0x00) },
  { name: 'fsb4_opt', type: new arrow.FixedSizeBinary(4), nullable: true, gen: (i) => (i % 11 === 3 ? null : bytes(0xde, 0xad, i % 4, 0xff)) },
  // list<float32>, 3-level LIST; item nullable. null list, empty list, list with a null item at known rows.
  {
    name: 'list_f32', type: new arrow.List(new arrow.Field('element', f32, true)), nullable: true,
    gen: (i) => {
      if (i % 13 === 0) return null
      if (i % 13 === 1) return []
      if (i % 13 === 2) return [1.5, null, -2.25]
      return Array.from({ length: (i % 4) + 1 }, (_, k) => i * 0.5 + k * 0.25)
    },
  },
  // LeRobot-style action: fixed_size_list<float32>[2], non-nullable field and items.
  { name: 'action', type: new arrow.FixedSizeList(2, new arrow.Field('element', f32, false)), nullable: false, gen: (i) => [i * 0.25, -i * 0.5] },
  // LeRobot-style image column: struct<bytes: binary, path: utf8>; path null at row 5, whole struct null at row 7.
  {
    name: 'image', type: new arrow.Struct([new arrow.Field('bytes', new arrow.Binary(), true), new arrow.Field('path', utf8, true)]), nullable: true,
    gen: (i) => (i === 7 ? null : { bytes: bytes(0x89, 0x50, 0x4e, 0x47, i & 255), path: i === 5 ? null : `frame_${String(i).padStart(6, '0')}.png` }),
  },
  // list<utf8>: null at i%17==3, empty at i%17==4.
  {
    name: 'list_str', type: new arrow.List(new arrow.Field('element', utf8, true)), nullable: true,
    gen: (i) => (i % 17 === 3 ? null : i % 17 === 4 ? [] : Array.from({ length: (i % 3) + 1 }, (_, k) => WORDS[(i + k) % WORDS.length])),
  },
]

// Canonical JSON form of any JS/arrow-js/hyparquet value.
function toJson(v) {
  if (v === null || v === undefined) return null
  if (typeof v === 'bigint') {
    if (v > BigInt(Number.MAX_SAFE_INTEGER) || v < BigInt(Number.MIN_SAFE_INTEGER)) throw new Error('int64 not JSON-safe')
    return Number(v)
  }
  if (v instanceof Uint8Array) return hex(v)
  if (typeof v === 'number' || typeof v === 'boolean' || typeof v === 'string') return v
  if (Array.isArray(v)) return v.map(toJson)
  if (v instanceof arrow.Vector) return Array.from({ length: v.length }, (_, k) => toJson(v.get(k)))
  if (ArrayBuffer.isView(v)) return Array.from(v, toJson) // typed arrays from list children
  if (typeof v.toJSON === 'function' && !(v instanceof Date)) v = v.toJSON() // arrow StructRow
  if (typeof v === 'object') return Object.fromEntries(Object.entries(v).map(([k, x]) => [k, toJson(x)]))
  throw new Error(`unhandled value ${v}`)
}

// ---------------------------------------------------------------- arrow table
function buildTable() {
  const fields = COLUMNS.map((c) => new arrow.Field(c.name, c.type, c.nullable))
  const schema = new arrow.Schema(fields)
  const children = COLUMNS.map((c) => {
    const vals = Array.from({ length: NROWS }, (_, i) => c.gen(i))
    const vec = arrow.vectorFromArray(vals, c.type)
    if (!c.nullable && vec.nullCount !== 0) throw new Error(`${c.name}: nulls in required column`)
    return vec.data[0]
  })
  const data = arrow.makeData({ type: new arrow.Struct(fields), length: NROWS, nullCount: 0, children })
  return new arrow.Table(schema, [new arrow.RecordBatch(schema, data)])
}

function expectedColumns() {
  return Object.fromEntries(COLUMNS.map((c) => [c.name, Array.from({ length: NROWS }, (_, i) => toJson(c.gen(i)))]))
}

// ---------------------------------------------------------------- variants
const CODECS = { uncompressed: 'UNCOMPRESSED', snappy: 'SNAPPY', gzip: 'GZIP', zstd: 'ZSTD' }
const VARIANTS = []
for (const codec of Object.keys(CODECS)) {
  for (const v of [1, 2]) {
    for (const enc of ['dict', 'plain']) {
      VARIANTS.push({
        file: `types_${codec}_v${v}_${enc}.parquet`,
        settings: { codec: CODECS[codec], writer_version: v === 1 ? '1.0' : '2.0', data_page_version: v, dictionary_enabled: enc === 'dict', encoding: enc === 'dict' ? 'default' : 'PLAIN' },
      })
    }
  }
}
// Extras: writer-version-2 default fallback encodings (DELTA_*, RLE booleans) without dictionary,
// and dictionary pages that overflow mid-chunk (dictionary pages + RLE_DICTIONARY pages + fallback pages).
VARIANTS.push({ file: 'types_snappy_v2_delta.parquet', settings: { codec: 'SNAPPY', writer_version: '2.0', data_page_version: 2, dictionary_enabled: false, encoding: 'default' } })
for (const v of [1, 2]) {
  VARIANTS.push({ file: `types_snappy_v${v}_dictfallback.parquet`, settings: { codec: 'SNAPPY', writer_version: v === 1 ? '1.0' : '2.0', data_page_version: v, dictionary_enabled: true, encoding: 'default', dictionary_page_size_limit: 64 } })
}

function writerProperties(s) {
  let b = new wasm.WriterPropertiesBuilder()
    .setCompression(wasm.Compression[s.codec])
    .setWriterVersion(s.writer_version === '1.0' ? wasm.WriterVersion.V1 : wasm.WriterVersion.V2)
    .setDictionaryEnabled(s.dictionary_enabled)
    .setMaxRowGroupSize(ROW_GROUP_ROWS)
    .setDataPageSizeLimit(DATA_PAGE_BYTES)
    .setWriteBatchSize(WRITE_BATCH)
    .setStatisticsEnabled(wasm.EnabledStatistics.Chunk)
  if (s.encoding !== 'default') b = b.setEncoding(wasm.Encoding[s.encoding])
  if (s.dictionary_page_size_limit) b = b.setDictionaryPageSizeLimit(s.dictionary_page_size_limit)
  return b.build()
}

// ---------------------------------------------------------------- inspection
function inspect(buf) {
  const ab = buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength)
  const md = parquetMetadata(ab)
  const view = new DataView(ab)
  const fileSet = { codec: new Set(), page_types: new Set(), encodings: new Set(), v2_is_compressed: new Set() }
  const columns = {}
  for (const rg of md.row_groups) {
    for (const cc of rg.columns) {
      const m = cc.meta_data
      const key = m.path_in_schema.join('.')
      const col = (columns[key] ??= { page_types: new Set(), encodings: new Set(), chunk_encodings: new Set(), pages: 0 })
      fileSet.codec.add(m.codec)
      m.encodings.forEach((e) => col.chunk_encodings.add(e))
      const start = Number(m.dictionary_page_offset ?? m.data_page_offset)
      const end = start + Number(m.total_compressed_size)
      const reader = { view, offset: start }
      let values = 0
      while (reader.offset < end) {
        const h = parquetHeader(reader)
        col.pages++
        col.page_types.add(h.type)
        const d = h.data_page_header ?? h.data_page_header_v2 ?? h.dictionary_page_header
        col.encodings.add(d.encoding)
        if (h.data_page_header) {
          col.encodings.add(h.data_page_header.definition_level_encoding)
          col.encodings.add(h.data_page_header.repetition_level_encoding)
        }
        if (h.data_page_header_v2) fileSet.v2_is_compressed.add(h.data_page_header_v2.is_compressed)
        if (h.data_page_header || h.data_page_header_v2) values += Number(d.num_values)
        reader.offset += h.compressed_page_size
      }
      if (reader.offset !== end) throw new Error(`${key}: page walk overran chunk`)
      if (values !== Number(m.num_values)) throw new Error(`${key}: page values ${values} != ${m.num_values}`)
    }
  }
  const sorted = (s) => [...s].sort()
  for (const c of Object.values(columns)) {
    for (const k of ['page_types', 'encodings', 'chunk_encodings']) c[k] = sorted(c[k])
    c.page_types.forEach((t) => fileSet.page_types.add(t))
    c.encodings.forEach((e) => fileSet.encodings.add(e))
  }
  return {
    created_by: md.created_by,
    version: md.version,
    row_groups: md.row_groups.map((rg) => Number(rg.num_rows)),
    codec: sorted(fileSet.codec).join(','),
    page_types: sorted(fileSet.page_types),
    encodings: sorted(fileSet.encodings),
    // DATA_PAGE_V2 is_compressed flags seen: arrow-rs stores a V2 page uncompressed (false) when compressing doesn't shrink it
    v2_is_compressed: sorted(fileSet.v2_is_compressed),
    columns,
  }
}

// ---------------------------------------------------------------- checks
function assertEqual(a, b, what) {
  const sa = JSON.stringify(a)
  const sb = JSON.stringify(b)
  if (sa !== sb) {
    const i = [...sa].findIndex((ch, k) => ch !== sb[k])
    throw new Error(`${what}: mismatch near ...${sa.slice(Math.max(0, i - 80), i + 80)}... vs ...${sb.slice(Math.max(0, i - 80), i + 80)}...`)
  }
}

function readBackWasm(buf) {
  const t = arrow.tableFromIPC(wasm.readParquet(buf).intoIPCStream())
  return { rows: t.numRows, columns: Object.fromEntries(t.schema.fields.map((f) => [f.name, toJson(t.getChild(f.name))])) }
}

async function readBackHyparquet(buf) {
  const ab = buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength)
  const rows = await parquetReadObjects({ file: ab, compressors, utf8: false })
  const names = COLUMNS.map((c) => c.name)
  return { rows: rows.length, columns: Object.fromEntries(names.map((n) => [n, rows.map((r) => toJson(r[n]))])) }
}

function checkClaims(v, meta) {
  const s = v.settings
  const wantPage = s.data_page_version === 2 ? 'DATA_PAGE_V2' : 'DATA_PAGE'
  const otherPage = s.data_page_version === 2 ? 'DATA_PAGE' : 'DATA_PAGE_V2'
  if (!meta.page_types.includes(wantPage) || meta.page_types.includes(otherPage)) throw new Error(`${v.file}: page types ${meta.page_types}`)
  if (meta.codec !== s.codec) throw new Error(`${v.file}: codec ${meta.codec}`)
  const hasDict = meta.page_types.includes('DICTIONARY_PAGE')
  if (hasDict !== s.dictionary_enabled) throw new Error(`${v.file}: dictionary pages present=${hasDict}`)
  if (s.encoding === 'PLAIN' && meta.encodings.some((e) => !['PLAIN', 'RLE', 'BIT_PACKED'].includes(e))) throw new Error(`${v.file}: encodings ${meta.encodings}`)
  if (meta.row_groups.length < 2) throw new Error(`${v.file}: expected several row groups`)
}

// Readable but compact: one line per column / per metadata entry.
function formatExpected(expected) {
  const J = JSON.stringify
  const files = Object.entries(expected).map(([file, e]) => {
    const { columns: mcols, ...mrest } = e.metadata
    const meta = Object.entries(mrest).map(([k, v]) => `      ${J(k)}: ${J(v)}`)
    meta.push(`      "columns": {\n${Object.entries(mcols).map(([k, v]) => `        ${J(k)}: ${J(v)}`).join(',\n')}\n      }`)
    const cols = Object.entries(e.columns).map(([k, v]) => `      ${J(k)}: ${J(v)}`)
    return `  ${J(file)}: {\n    "rows": ${e.rows},\n    "settings": ${J(e.settings)},\n    "metadata": {\n${meta.join(',\n')}\n    },\n    "columns": {\n${cols.join(',\n')}\n    }\n  }`
  })
  return `{\n${files.join(',\n')}\n}\n`
}

// ---------------------------------------------------------------- main
async function main() {
  fs.rmSync(OUT, { recursive: true, force: true })
  fs.mkdirSync(OUT, { recursive: true })
  const table = buildTable()
  const wasmTable = () => wasm.Table.fromIPCStream(arrow.tableToIPC(table, 'stream'))
  const cols = expectedColumns()
  const expected = {}
  for (const v of VARIANTS) {
    const buf = wasm.writeParquet(wasmTable(), writerProperties(v.settings))
    fs.writeFileSync(path.join(OUT, v.file), buf)
    const want = { rows: NROWS, columns: cols }
    assertEqual(readBackWasm(buf), want, `${v.file} (parquet-wasm read)`)
    assertEqual(await readBackHyparquet(buf), want, `${v.file} (hyparquet read)`)
    const metadata = inspect(buf)
    checkClaims(v, metadata)
    const settings = { ...v.settings, max_row_group_size: ROW_GROUP_ROWS, data_page_size_limit: DATA_PAGE_BYTES, write_batch_size: WRITE_BATCH, writer: 'parquet-wasm 0.8.0 (arrow-rs)' }
    expected[v.file] = { rows: NROWS, settings, metadata, columns: cols }
    console.log(`${v.file.padEnd(38)} ${String(buf.length).padStart(7)} B  ${metadata.codec.padEnd(12)} ${metadata.page_types.join(',').padEnd(36)} ${metadata.encodings.join(',')}`)
  }
  fs.writeFileSync(path.join(OUT, 'expected.json'), formatExpected(expected))
}

await main()
