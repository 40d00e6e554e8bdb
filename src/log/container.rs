//! The MCAP container, read record by record, with every length bounded by the file and
//! every checksum checked before anything in its scope is used: a chunk's records reach
//! the caller only after its CRC matched (a chunk without one is damage: granlog always
//! writes one), the data section's CRC is checked at its `DataEnd`, the summary's at the
//! footer, and bytes after the closing magic are damage. Nothing is allocated from a
//! length field before that length is known to fit in what is left of the file (or, for a
//! decompressed chunk, in [`Limits::record`]).
//!
//! Only the records a granlog reader needs are decoded (header, schemas, channels,
//! metadata, messages, chunks, statistics, footer); indexes are skipped in a pass. For
//! random access, [`read_summary`] reads a finalized file's summary section from its end
//! (its CRC checked) and [`ChunkReader`] one chunk where its Chunk Index says (its CRC
//! checked); the data section's CRC is then not checked (it needs a whole pass). Written from the
//! MCAP specification (<https://mcap.dev/spec>); uses `zstd` and `crc32fast`.

use std::collections::BTreeMap;
use std::io::Read;

/// The MCAP magic, at both ends of a file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const ATTACHMENT: u8 = 0x09;
    pub const ATTACHMENT_INDEX: u8 = 0x0A;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const METADATA_INDEX: u8 = 0x0D;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;

    /// The specification's name of the record with `opcode`, for messages (a reader of
    /// a damage line should not need the opcode table).
    pub fn name(opcode: u8) -> String {
        let known = [
            "header",
            "footer",
            "schema",
            "channel",
            "message",
            "chunk",
            "message index",
            "chunk index",
            "attachment",
            "attachment index",
            "statistics",
            "metadata",
            "metadata index",
            "summary offset",
            "data end",
        ];
        match opcode {
            1..=15 => format!("{} record", known[opcode as usize - 1]),
            _ => format!("record of unknown opcode 0x{opcode:02x}"),
        }
    }
}

/// One record of interest, borrowed from the reader's buffers.
#[derive(Debug)]
pub enum Item<'a> {
    /// The header (first record).
    Header {
        /// Profile string.
        profile: &'a str,
        /// Library string.
        library: &'a str,
    },
    /// A schema of the data section.
    Schema {
        /// Schema id.
        id: u16,
        /// Schema name.
        name: &'a str,
        /// Schema encoding.
        encoding: &'a str,
        /// Schema data.
        data: &'a [u8],
    },
    /// A channel of the data section.
    Channel {
        /// Channel id.
        id: u16,
        /// Its schema.
        schema_id: u16,
        /// Topic.
        topic: &'a str,
        /// Message encoding.
        encoding: &'a str,
    },
    /// A Metadata record.
    Metadata {
        /// Its name.
        name: &'a str,
        /// Its key-value pairs.
        map: BTreeMap<String, String>,
    },
    /// A message.
    Message {
        /// Channel id.
        channel: u16,
        /// Log time.
        log_time: u64,
        /// Publish time.
        publish_time: u64,
        /// The message bytes.
        data: &'a [u8],
    },
    /// The summary's Statistics record.
    Statistics(Statistics),
}

/// What a Statistics record says.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Statistics {
    /// Messages in the file.
    pub message_count: u64,
    /// Chunks in the file.
    pub chunk_count: u32,
    /// Messages per channel id.
    pub channel_message_counts: BTreeMap<u16, u64>,
}

/// How the container pass ended.
#[derive(Debug, Clone, Default)]
pub struct ContainerEnd {
    /// The footer and closing magic were read, with nothing after them.
    pub finalized: bool,
    /// Where and why the readable part ends, if it ends early.
    pub damage: Option<String>,
    /// The caller stopped the pass.
    pub stopped: bool,
    /// Chunks read whole (CRC checked).
    pub chunks: u32,
    /// Bytes read from the file.
    pub offset: u64,
}

/// Largest lengths accepted.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Bytes in the file (a record is never longer than what is left of it).
    pub file: u64,
    /// Largest decompressed chunk.
    pub record: usize,
}

/// Whether to go on after an item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Next {
    /// Read on.
    Continue,
    /// Stop the pass.
    Stop,
}

/// Why the container pass could not even start: not an MCAP file.
#[derive(Debug, Clone, PartialEq)]
pub struct NotMcap(pub String);

/// Either damage found in the file (the pass ends there), or the caller's error.
enum Stop<E> {
    Damage(String),
    Caller(E),
    Done,
}

impl<E> From<String> for Stop<E> {
    fn from(s: String) -> Self {
        Stop::Damage(s)
    }
}

/// A bounds-checked little-endian reader over one record's body.
struct Body<'a> {
    data: &'a [u8],
    at: usize,
}

impl<'a> Body<'a> {
    fn new(data: &'a [u8]) -> Self {
        Body { data, at: 0 }
    }
    fn take(&mut self, k: usize) -> Result<&'a [u8], String> {
        let end = self
            .at
            .checked_add(k)
            .filter(|&e| e <= self.data.len())
            .ok_or_else(|| format!("a field of {k} bytes runs past its record"))?;
        let s = &self.data[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u16(&mut self) -> Result<u16, String> {
        Ok(u16::from_le_bytes(self.take(2)?.try_into().unwrap()))
    }
    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    /// A string: u32 length (checked against the record), then UTF-8 bytes.
    fn string(&mut self) -> Result<&'a str, String> {
        let len = self.u32()? as usize;
        std::str::from_utf8(self.take(len)?).map_err(|_| "a string is not UTF-8".to_string())
    }
    /// A u32 byte length, then that many bytes.
    fn bytes_u32(&mut self) -> Result<&'a [u8], String> {
        let len = self.u32()? as usize;
        self.take(len)
    }
    fn rest(&mut self) -> &'a [u8] {
        let s = &self.data[self.at..];
        self.at = self.data.len();
        s
    }
    /// A map of strings to strings: u32 byte length, then key and value strings.
    fn string_map(&mut self) -> Result<BTreeMap<String, String>, String> {
        let mut inner = Body::new(self.bytes_u32()?);
        let mut map = BTreeMap::new();
        while inner.at < inner.data.len() {
            let (k, v) = (inner.string()?, inner.string()?);
            if map.insert(k.to_string(), v.to_string()).is_some() {
                return Err(format!("metadata key '{k}' twice"));
            }
        }
        Ok(map)
    }
}

/// Reads `MAGIC`, then every record until the footer and the closing magic, calling
/// `on` for each [`Item`]. Damage (a cut, a bad length, a checksum that does not match, a
/// record out of place) ends the pass and is described in [`ContainerEnd::damage`]; an
/// error from `on` ends it and is returned as is. A file that does not start with the
/// magic and a header is [`NotMcap`].
pub fn read_container<E>(
    file: impl Read,
    limits: Limits,
    mut on: impl FnMut(Item) -> Result<Next, E>,
) -> Result<Result<ContainerEnd, NotMcap>, E> {
    let mut r = Source {
        r: std::io::BufReader::with_capacity(256 << 10, file),
        offset: 0,
        crc: crc32fast::Hasher::new(),
    };
    let mut end = ContainerEnd::default();
    let mut magic = [0u8; 8];
    let mut got = 0;
    while got < magic.len() {
        match r.read_some(&mut magic[got..]) {
            Ok(0) => break,
            Ok(k) => got += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(_) => break,
        }
    }
    match got {
        0 => return Ok(Err(NotMcap("empty: 0 bytes".into()))),
        8 if &magic == MAGIC => {}
        8 => return Ok(Err(NotMcap("no MCAP magic at its start".into()))),
        _ => {
            let what = format!("{got} bytes, shorter than the MCAP magic");
            return Ok(Err(NotMcap(what)));
        }
    }
    let mut pass = Pass {
        limits,
        body: Vec::new(),
        chunk: Vec::new(),
        decompressor: None,
        section: Section::Start,
        chunks: 0,
    };
    let outcome = pass.records(&mut r, &mut on);
    end.offset = r.offset;
    end.chunks = pass.chunks;
    match outcome {
        Ok(()) => end.finalized = true,
        Err(Stop::Done) => end.stopped = true,
        Err(Stop::Caller(e)) => return Err(e),
        Err(Stop::Damage(d)) => {
            if pass.section == Section::Start {
                return Ok(Err(NotMcap(d)));
            }
            end.damage = Some(d);
        }
    }
    Ok(Ok(end))
}

/// The file, counted and checksummed as it is read.
struct Source<R> {
    r: R,
    offset: u64,
    crc: crc32fast::Hasher,
}

impl<R: Read> Source<R> {
    /// Reads what comes, up to `buf.len()` bytes (0: the end of the file).
    fn read_some(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let k = self.r.read(buf)?;
        self.offset += k as u64;
        self.crc.update(&buf[..k]);
        Ok(k)
    }

    fn read_exact(&mut self, buf: &mut [u8]) -> std::io::Result<()> {
        self.r.read_exact(buf)?;
        self.offset += buf.len() as u64;
        self.crc.update(buf);
        Ok(())
    }

    /// Reads exactly `buf.len()` bytes, or says where the file ended.
    fn fill(&mut self, buf: &mut [u8], what: &str) -> Result<(), String> {
        let at = self.offset;
        self.read_exact(buf).map_err(|e| match e.kind() {
            std::io::ErrorKind::UnexpectedEof => {
                format!("the file ends inside {what} starting at byte {at}")
            }
            _ => format!("read error at byte {at}: {e}"),
        })
    }

    /// Restarts the checksum (the summary's starts after `DataEnd`).
    fn restart_crc(&mut self) -> u32 {
        std::mem::take(&mut self.crc).finalize()
    }
}

/// Where in the file the pass is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Section {
    /// Before the header.
    Start,
    /// Data section.
    Data,
    /// After `DataEnd`.
    Summary,
}

struct Pass {
    limits: Limits,
    body: Vec<u8>,
    chunk: Vec<u8>,
    decompressor: Option<zstd::bulk::Decompressor<'static>>,
    section: Section,
    chunks: u32,
}

impl Pass {
    fn records<R: Read, E>(
        &mut self,
        r: &mut Source<R>,
        on: &mut impl FnMut(Item) -> Result<Next, E>,
    ) -> Result<(), Stop<E>> {
        loop {
            let at = r.offset;
            let crc_before = r.crc.clone();
            let mut head = [0u8; 9];
            match r.read_exact(&mut head) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
                    return Err(Stop::Damage(if r.offset == at {
                        format!("the file ends after byte {at}, before its footer")
                    } else {
                        format!("the file ends inside the record starting at byte {at}")
                    }));
                }
                Err(e) => return Err(Stop::Damage(format!("read error at byte {at}: {e}"))),
            }
            let opcode = head[0];
            let len = u64::from_le_bytes(head[1..].try_into().unwrap());
            let left = self.limits.file.saturating_sub(r.offset);
            // The writer puts a chunk's length in when it closes the chunk: a run
            // killed while it filled one leaves the placeholder.
            if len == u64::MAX && opcode == op::CHUNK {
                return Err(Stop::Damage(format!(
                    "the chunk at byte {at} was never closed: the writer stopped while it \
                     filled it, {left} bytes after its start"
                )));
            }
            if len > left {
                return Err(Stop::Damage(format!(
                    "the {} at byte {at} claims {len} bytes, but the file has only {left} \
                     after it: the file was cut short, or the length is damaged",
                    op::name(opcode)
                )));
            }
            if self.section == Section::Start && opcode != op::HEADER {
                return Err(Stop::Damage(
                    "the first record is not an MCAP header".into(),
                ));
            }
            // The data section's checksum covers everything before DataEnd.
            if opcode == op::DATA_END && self.section == Section::Data {
                let computed = crc_before.finalize();
                let mut body = [0u8; 4];
                if len != 4 {
                    return Err(Stop::Damage(format!(
                        "DataEnd at byte {at} is {len} bytes long, not 4"
                    )));
                }
                r.fill(&mut body, "DataEnd")?;
                let stored = u32::from_le_bytes(body);
                // 0: "not computed" (the specification's word; granlog computes it).
                if stored != 0 && stored != computed {
                    return Err(Stop::Damage(format!(
                        "the data section's CRC does not match (stored {stored:08x}, \
                         computed {computed:08x}): damage outside the chunks"
                    )));
                }
                r.restart_crc();
                self.section = Section::Summary;
                continue;
            }
            if opcode == op::FOOTER {
                return self.footer(r, at, len);
            }
            let mut body = std::mem::take(&mut self.body);
            body.resize(len as usize, 0);
            let filled = r.fill(&mut body, &format!("the {}", op::name(opcode)));
            let outcome = filled
                .map_err(Stop::Damage)
                .and_then(|()| self.record(opcode, &body, at, on));
            self.body = body;
            outcome?;
        }
    }

    /// The footer: its summary CRC, then the closing magic, then nothing.
    fn footer<R: Read, E>(&mut self, r: &mut Source<R>, at: u64, len: u64) -> Result<(), Stop<E>> {
        if self.section == Section::Data {
            return Err(Stop::Damage(format!(
                "the footer at byte {at} comes without a DataEnd record"
            )));
        }
        if len != 20 {
            return Err(Stop::Damage(format!(
                "the footer at byte {at} is {len} bytes long, not 20"
            )));
        }
        let mut fields = [0u8; 16];
        r.fill(&mut fields, "the footer")?;
        let computed = r.restart_crc();
        let mut crc = [0u8; 4];
        r.fill(&mut crc, "the footer")?;
        let stored = u32::from_le_bytes(crc);
        if stored != 0 && stored != computed {
            return Err(Stop::Damage(format!(
                "the summary section's CRC does not match (stored {stored:08x}, computed \
                 {computed:08x})"
            )));
        }
        let mut magic = [0u8; 8];
        r.fill(&mut magic, "the closing magic")?;
        if &magic != MAGIC {
            return Err(Stop::Damage("no MCAP magic after the footer".into()));
        }
        let mut extra = [0u8; 1];
        match r.r.read(&mut extra) {
            Ok(0) => Ok(()),
            Ok(_) => Err(Stop::Damage(format!(
                "bytes after the end of the MCAP file (byte {})",
                r.offset
            ))),
            Err(e) => Err(Stop::Damage(format!("read error after the footer: {e}"))),
        }
    }

    /// One record of the data or summary section.
    fn record<E>(
        &mut self,
        opcode: u8,
        body: &[u8],
        at: u64,
        on: &mut impl FnMut(Item) -> Result<Next, E>,
    ) -> Result<(), Stop<E>> {
        let place = |e: String| Stop::Damage(format!("record at byte {at}: {e}"));
        let mut b = Body::new(body);
        match (opcode, self.section) {
            (op::HEADER, Section::Start) => {
                let profile = b.string().map_err(place)?;
                let library = b.string().map_err(place)?;
                self.section = Section::Data;
                emit(on, Item::Header { profile, library })
            }
            (op::HEADER, _) => Err(place("a second header".into())),
            (op::CHUNK, Section::Data) => self.chunk(body, at, on),
            (op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA, Section::Data) => {
                item(opcode, &mut b, on).map_err(|s| match s {
                    Stop::Damage(d) => place(d),
                    other => other,
                })
            }
            (op::STATISTICS, Section::Summary) => {
                let stats = statistics(&mut b).map_err(place)?;
                emit(on, Item::Statistics(stats))
            }
            // Repeated in the summary for random access; the data section's are used.
            (op::SCHEMA | op::CHANNEL, Section::Summary) => Ok(()),
            (
                op::MESSAGE_INDEX
                | op::CHUNK_INDEX
                | op::ATTACHMENT
                | op::ATTACHMENT_INDEX
                | op::METADATA_INDEX
                | op::SUMMARY_OFFSET,
                _,
            ) => Ok(()),
            (0x80..=0xff, _) => Ok(()), // private records: not ours to read
            (op::DATA_END, _) => Err(place("a second DataEnd".into())),
            (opcode, section) => Err(place(format!(
                "a {} where it does not belong ({section:?} section)",
                op::name(opcode)
            ))),
        }
    }

    /// A chunk: its header, its records decompressed and checked against its CRC, then
    /// every record inside.
    fn chunk<E>(
        &mut self,
        body: &[u8],
        at: u64,
        on: &mut impl FnMut(Item) -> Result<Next, E>,
    ) -> Result<(), Stop<E>> {
        let bad = |e: String| Stop::Damage(format!("chunk at byte {at}: {e}"));
        let mut b = Body::new(body);
        let _start = b.u64().map_err(bad)?;
        let _end = b.u64().map_err(bad)?;
        let size = b.u64().map_err(bad)?;
        let crc = b.u32().map_err(bad)?;
        let compression = b.string().map_err(bad)?.to_string();
        let compressed_size = b.u64().map_err(bad)?;
        let compressed = b.take(compressed_size as usize).map_err(bad)?;
        if crc == 0 {
            return Err(bad(
                "no CRC (0, \"not computed\"; granlog always writes one)".into(),
            ));
        }
        if size > self.limits.record as u64 {
            return Err(bad(format!(
                "it claims {size} bytes decompressed, more than {} this file can hold",
                self.limits.record
            )));
        }
        let mut records = std::mem::take(&mut self.chunk);
        let unpacked = self.unpack(&compression, compressed, size as usize, &mut records);
        let checked = unpacked.and_then(|()| {
            let computed = crc32fast::hash(&records);
            if computed == crc {
                Ok(())
            } else {
                Err(format!(
                    "its CRC does not match (stored {crc:08x}, computed {computed:08x})"
                ))
            }
        });
        let outcome = checked.map_err(bad).and_then(|()| {
            inner_records(&records, on).map_err(|s| match s {
                Stop::Damage(d) => bad(d),
                other => other,
            })
        });
        self.chunk = records;
        self.chunks += 1;
        outcome
    }

    /// Decompresses (or copies) a chunk's records into `out`, exactly `size` bytes.
    fn unpack(
        &mut self,
        compression: &str,
        compressed: &[u8],
        size: usize,
        out: &mut Vec<u8>,
    ) -> Result<(), String> {
        out.clear();
        match compression {
            "" => out.extend_from_slice(compressed),
            "zstd" => {
                if self.decompressor.is_none() {
                    self.decompressor = Some(
                        zstd::bulk::Decompressor::new()
                            .map_err(|e| format!("zstd cannot start: {e}"))?,
                    );
                }
                let d = self.decompressor.as_mut().expect("just made");
                out.reserve(size);
                d.decompress_to_buffer(compressed, out)
                    .map_err(|e| format!("zstd cannot decompress it: {e}"))?;
            }
            other => return Err(format!("compression '{other}', granlog writes zstd")),
        }
        if out.len() != size {
            return Err(format!(
                "{} bytes decompressed, its header says {size}",
                out.len()
            ));
        }
        Ok(())
    }
}

fn emit<E>(on: &mut impl FnMut(Item) -> Result<Next, E>, item: Item) -> Result<(), Stop<E>> {
    match on(item) {
        Ok(Next::Continue) => Ok(()),
        Ok(Next::Stop) => Err(Stop::Done),
        Err(e) => Err(Stop::Caller(e)),
    }
}

/// The records inside a chunk: schemas, channels and messages only.
fn inner_records<E>(
    records: &[u8],
    on: &mut impl FnMut(Item) -> Result<Next, E>,
) -> Result<(), Stop<E>> {
    let mut b = Body::new(records);
    while b.at < records.len() {
        let at = b.at;
        let opcode = b.take(1).map_err(|_| "cut record".to_string())?[0];
        let len = b.u64()?;
        let body = b
            .take(usize::try_from(len).unwrap_or(usize::MAX))
            .map_err(|_| format!("its record at offset {at} runs past the chunk"))?;
        match opcode {
            op::SCHEMA | op::CHANNEL | op::MESSAGE => item(opcode, &mut Body::new(body), on)?,
            other => {
                return Err(Stop::Damage(format!(
                    "a {} inside it, at offset {at}",
                    op::name(other)
                )))
            }
        }
    }
    Ok(())
}

/// Schema, Channel, Message and Metadata records.
fn item<E>(
    opcode: u8,
    b: &mut Body,
    on: &mut impl FnMut(Item) -> Result<Next, E>,
) -> Result<(), Stop<E>> {
    let item = match opcode {
        op::SCHEMA => Item::Schema {
            id: b.u16()?,
            name: b.string()?,
            encoding: b.string()?,
            data: b.bytes_u32()?,
        },
        op::CHANNEL => {
            let (id, schema_id) = (b.u16()?, b.u16()?);
            let (topic, encoding) = (b.string()?, b.string()?);
            b.string_map()?;
            Item::Channel {
                id,
                schema_id,
                topic,
                encoding,
            }
        }
        op::MESSAGE => {
            let channel = b.u16()?;
            let _sequence = b.u32()?;
            let (log_time, publish_time) = (b.u64()?, b.u64()?);
            Item::Message {
                channel,
                log_time,
                publish_time,
                data: b.rest(),
            }
        }
        op::METADATA => Item::Metadata {
            name: b.string()?,
            map: b.string_map()?,
        },
        _ => unreachable!("called for these four opcodes only"),
    };
    if b.at != b.data.len() {
        return Err(Stop::Damage(format!(
            "{} bytes left over in a {}",
            b.data.len() - b.at,
            op::name(opcode)
        )));
    }
    emit(on, item)
}

fn statistics(b: &mut Body) -> Result<Statistics, String> {
    let message_count = b.u64()?;
    let _schemas = b.u16()?;
    let _channels = b.u32()?;
    let _attachments = b.u32()?;
    let _metadata = b.u32()?;
    let chunk_count = b.u32()?;
    let _start = b.u64()?;
    let _end = b.u64()?;
    let mut inner = Body::new(b.bytes_u32()?);
    let mut channel_message_counts = BTreeMap::new();
    while inner.at < inner.data.len() {
        channel_message_counts.insert(inner.u16()?, inner.u64()?);
    }
    Ok(Statistics {
        message_count,
        chunk_count,
        channel_message_counts,
    })
}

/// One Chunk Index record of the summary: where a chunk is and what it spans.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChunkEntry {
    /// Smallest `log_time` of its messages.
    pub start_time: u64,
    /// Largest `log_time` of its messages.
    pub end_time: u64,
    /// Where the chunk record starts in the file.
    pub offset: u64,
    /// The chunk record's length, opcode and length field included.
    pub length: u64,
    /// The channels it holds messages of (its message indexes' channel ids).
    pub channels: Vec<u16>,
}

/// What the summary section of a finalized file gives for random access.
#[derive(Debug, Clone, Default)]
pub struct SummaryIndex {
    /// Channel id and topic of every Channel record of the summary.
    pub channels: Vec<(u16, String)>,
    /// Every Chunk Index record, in file order.
    pub chunks: Vec<ChunkEntry>,
    /// The Statistics record.
    pub statistics: Option<Statistics>,
}

/// The footer's length field: summary start, summary offset start, summary CRC.
const FOOTER_BODY: u64 = 20;

/// Reads the summary section of a finalized MCAP file from its end: the footer and the
/// closing magic, then the summary's records, whose CRC (the footer's) must match. An
/// error says why the file cannot be read this way (not finalized, no summary, damage);
/// a reader then falls back on a pass through the file.
pub fn read_summary<F: Read + std::io::Seek>(
    file: &mut F,
    limits: Limits,
) -> Result<SummaryIndex, String> {
    use std::io::SeekFrom;
    let tail = 1 + 8 + FOOTER_BODY + MAGIC.len() as u64;
    if limits.file < tail + MAGIC.len() as u64 {
        return Err("too short to have a footer".into());
    }
    let footer_at = limits.file - tail;
    let mut footer = [0u8; 1 + 8 + 20 + 8];
    file.seek(SeekFrom::Start(footer_at))
        .and_then(|_| file.read_exact(&mut footer))
        .map_err(|e| format!("cannot read its footer: {e}"))?;
    if footer[0] != op::FOOTER
        || u64::from_le_bytes(footer[1..9].try_into().unwrap()) != FOOTER_BODY
        || &footer[29..] != MAGIC
    {
        return Err("no footer and closing magic at its end (not finalized)".into());
    }
    let summary_start = u64::from_le_bytes(footer[9..17].try_into().unwrap());
    let stored = u32::from_le_bytes(footer[25..29].try_into().unwrap());
    if summary_start == 0 {
        return Err("no summary section".into());
    }
    if summary_start < MAGIC.len() as u64 || summary_start > footer_at {
        return Err(format!(
            "the footer's summary start {summary_start} is outside the file"
        ));
    }
    let len = (footer_at - summary_start) as usize;
    if len > limits.record {
        return Err(format!(
            "a summary section of {len} bytes, more than this file can hold"
        ));
    }
    let mut summary = vec![0u8; len];
    file.seek(SeekFrom::Start(summary_start))
        .and_then(|_| file.read_exact(&mut summary))
        .map_err(|e| format!("cannot read its summary section: {e}"))?;
    let mut crc = crc32fast::Hasher::new();
    crc.update(&summary);
    crc.update(&footer[..25]);
    let computed = crc.finalize();
    if stored == 0 || stored != computed {
        return Err(format!(
            "the summary section's CRC does not match (stored {stored:08x}, computed \
             {computed:08x})"
        ));
    }
    let mut index = SummaryIndex::default();
    let mut b = Body::new(&summary);
    while b.at < summary.len() {
        let at = summary_start + b.at as u64;
        let place = |e: String| format!("summary record at byte {at}: {e}");
        let opcode = b.take(1).map_err(place)?[0];
        let len = b.u64().map_err(place)?;
        let body = b
            .take(usize::try_from(len).unwrap_or(usize::MAX))
            .map_err(|_| place("it runs past the summary section".into()))?;
        let mut r = Body::new(body);
        match opcode {
            op::CHANNEL => {
                let id = r.u16().map_err(place)?;
                let _schema = r.u16().map_err(place)?;
                let topic = r.string().map_err(place)?;
                index.channels.push((id, topic.to_string()));
            }
            op::CHUNK_INDEX => index.chunks.push(chunk_entry(&mut r).map_err(place)?),
            op::STATISTICS => index.statistics = Some(statistics(&mut r).map_err(place)?),
            _ => {}
        }
    }
    for (k, c) in index.chunks.iter().enumerate() {
        let fits = c
            .offset
            .checked_add(c.length)
            .is_some_and(|e| e <= summary_start);
        if !fits || c.length < 9 || c.offset < MAGIC.len() as u64 {
            return Err(format!("chunk index {k} points outside the data section"));
        }
    }
    Ok(index)
}

fn chunk_entry(b: &mut Body) -> Result<ChunkEntry, String> {
    let start_time = b.u64()?;
    let end_time = b.u64()?;
    let offset = b.u64()?;
    let length = b.u64()?;
    let mut offsets = Body::new(b.bytes_u32()?);
    let mut channels = Vec::new();
    while offsets.at < offsets.data.len() {
        channels.push(offsets.u16()?);
        offsets.u64()?;
    }
    Ok(ChunkEntry {
        start_time,
        end_time,
        offset,
        length,
        channels,
    })
}

/// Reads single chunks by their index entry: the chunk record, its CRC checked before
/// any record inside is handed on, as in [`read_container`]. One per thread (it keeps a
/// decompressor and its buffers).
pub struct ChunkReader {
    pass: Pass,
}

impl ChunkReader {
    /// A reader of the chunks of a file within `limits`.
    pub fn new(limits: Limits) -> Self {
        ChunkReader {
            pass: Pass {
                limits,
                body: Vec::new(),
                chunk: Vec::new(),
                decompressor: None,
                section: Section::Data,
                chunks: 0,
            },
        }
    }

    /// Reads the chunk `entry` names and calls `on` for every record inside it (schemas,
    /// channels, messages). `Ok(Err(why))`: the chunk is damaged or not where the index
    /// says; its records were not used.
    pub fn read<F: Read + std::io::Seek, E>(
        &mut self,
        file: &mut F,
        entry: &ChunkEntry,
        mut on: impl FnMut(Item) -> Result<Next, E>,
    ) -> Result<Result<(), String>, E> {
        use std::io::SeekFrom;
        let at = entry.offset;
        let mut body = std::mem::take(&mut self.pass.body);
        let read = (|| {
            let mut head = [0u8; 9];
            file.seek(SeekFrom::Start(at))
                .and_then(|_| file.read_exact(&mut head))
                .map_err(|e| format!("cannot read the chunk at byte {at}: {e}"))?;
            let len = u64::from_le_bytes(head[1..].try_into().unwrap());
            if head[0] != op::CHUNK || len != entry.length - 9 {
                return Err(format!("no chunk of {} bytes at byte {at}", entry.length));
            }
            if len > self.pass.limits.record as u64 {
                return Err(format!(
                    "the chunk at byte {at} is longer than this file can hold"
                ));
            }
            body.resize(len as usize, 0);
            file.read_exact(&mut body)
                .map_err(|e| format!("cannot read the chunk at byte {at}: {e}"))
        })();
        let outcome = match read {
            Err(why) => Ok(Err(why)),
            Ok(()) => match self.pass.chunk(&body, at, &mut on) {
                Ok(()) | Err(Stop::Done) => Ok(Ok(())),
                Err(Stop::Damage(d)) => Ok(Err(d)),
                Err(Stop::Caller(e)) => Err(e),
            },
        };
        self.pass.body = body;
        outcome
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn damage_lines_name_records_as_the_specification_does() {
        assert_eq!(op::name(op::HEADER), "header record");
        assert_eq!(op::name(op::CHUNK), "chunk record");
        assert_eq!(op::name(op::DATA_END), "data end record");
        assert_eq!(op::name(0x42), "record of unknown opcode 0x42");
        assert_eq!(op::name(0), "record of unknown opcode 0x00");
    }

    fn write_small(path: &std::path::Path) -> Vec<u8> {
        let mut w = mcap::WriteOptions::new()
            .profile("test")
            .compression(Some(mcap::Compression::Zstd))
            .create(std::io::BufWriter::new(
                std::fs::File::create(path).unwrap(),
            ))
            .unwrap();
        let s = w.add_schema("s", "jsonschema", b"{}").unwrap();
        let c = w.add_channel(s, "/a", "json", &BTreeMap::new()).unwrap();
        for k in 0..10u64 {
            let header = mcap::records::MessageHeader {
                channel_id: c,
                sequence: 0,
                log_time: k,
                publish_time: k,
            };
            w.write_to_known_channel(&header, format!("{{\"k\":{k}}}").as_bytes())
                .unwrap();
        }
        w.finish().unwrap();
        drop(w);
        std::fs::read(path).unwrap()
    }

    fn read(bytes: &[u8]) -> (Vec<u64>, Result<ContainerEnd, NotMcap>) {
        let mut times = Vec::new();
        let limits = Limits {
            file: bytes.len() as u64,
            record: 1 << 20,
        };
        let end = read_container::<()>(bytes, limits, |item| {
            if let Item::Message { log_time, .. } = item {
                times.push(log_time);
            }
            Ok(Next::Continue)
        })
        .unwrap();
        (times, end)
    }

    #[test]
    fn a_whole_file_reads_and_every_cut_is_damage() {
        let dir = std::env::temp_dir().join(format!("granlog-container-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let bytes = write_small(&dir.join("a.mcap"));
        let (times, end) = read(&bytes);
        let end = end.unwrap();
        assert!(end.finalized && end.damage.is_none(), "{end:?}");
        assert_eq!(times, (0..10).collect::<Vec<_>>());
        let header_end = 17 + u64::from_le_bytes(bytes[9..17].try_into().unwrap()) as usize;
        for cut in 0..bytes.len() {
            match read(&bytes[..cut]).1 {
                Err(NotMcap(_)) => assert!(cut < header_end, "cut at {cut} called not MCAP"),
                Ok(end) => assert!(!end.finalized && end.damage.is_some(), "cut at {cut}"),
            }
        }
        let mut longer = bytes.clone();
        longer.push(0);
        let end = read(&longer).1.unwrap();
        assert!(end.damage.unwrap().contains("after the end"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn every_bit_flip_is_damage_or_changes_nothing_read() {
        let dir = std::env::temp_dir().join(format!("granlog-container-f-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let bytes = write_small(&dir.join("a.mcap"));
        let (times, _) = read(&bytes);
        for at in 0..bytes.len() {
            let mut b = bytes.clone();
            b[at] ^= 0x04;
            match read(&b) {
                (_, Err(_)) => {}
                (_, Ok(end)) if end.damage.is_some() => {}
                (t, Ok(_)) => assert_eq!(t, times, "flip at byte {at} went unnoticed"),
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
