// The peer readers for bench/ingest (bench_ingest runs this): decodes every column of FILE, REPEAT times, with
// hyparquet (pure JavaScript) and parquet-wasm (arrow-rs compiled to WebAssembly), and prints
// one JSON line of seconds per reader. Uses tests/parquet_fixtures/node_modules (npm ci there).
import fs from 'node:fs'
import { parquetReadObjects } from 'hyparquet'
import { compressors } from 'hyparquet-compressors'
import * as wasm from 'parquet-wasm'

const [file, repeatArg] = process.argv.slice(2)
const repeat = Number(repeatArg || 1)
const bytes = fs.readFileSync(file)
const ab = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength)

let rows = 0
let t0 = process.hrtime.bigint()
for (let i = 0; i < repeat; i++) rows += (await parquetReadObjects({ file: ab, compressors })).length
const hyparquet = Number(process.hrtime.bigint() - t0) / 1e9

t0 = process.hrtime.bigint()
for (let i = 0; i < repeat; i++) rows += wasm.readParquet(new Uint8Array(ab)).numRows ?? 0
const parquetWasm = Number(process.hrtime.bigint() - t0) / 1e9

console.log(JSON.stringify({ hyparquet, parquet_wasm: parquetWasm, rows }))
