#include "storage/postgres.h"

#include <arpa/inet.h>

#include <algorithm>
#include <cstring>
#include <utility>

namespace robotteam::storage::internal {

namespace {

constexpr Oid kInt8Oid = 20;
constexpr Oid kTextOid = 25;
constexpr Oid kByteaOid = 17;

// libpq's messages end with a newline and may continue on indented lines ("\tIs the server
// running ..."): one line, parts separated by "; ".
std::string OneLine(std::string_view text) {
  std::string out;
  bool pending_separator = false;
  for (char c : text) {
    if (c == '\n' || c == '\r') {
      pending_separator = true;
      continue;
    }
    if (pending_separator) {
      while (!out.empty() && out.back() == ' ') out.pop_back();
      if (!out.empty()) out += "; ";
      pending_separator = false;
      if (c == '\t' || c == ' ') continue;
    }
    if (c == '\t') c = ' ';
    if (c == ' ' && !out.empty() && out.back() == ' ') continue;
    out += c;
  }
  while (!out.empty() && (out.back() == ' ' || out.back() == ';')) out.pop_back();
  return out;
}

// The server's notices (e.g. "table does not exist, skipping") are not the caller's business.
void IgnoreNotice(void*, const char*) {}

}  // namespace

StatusCode CodeForSqlState(std::string_view state) {
  if (state.size() != 5) return StatusCode::kUnavailable;  // no SQLSTATE: the connection broke
  if (state.starts_with("08")) return StatusCode::kUnavailable;
  if (state == "57P01" || state == "57P02" || state == "57P03") return StatusCode::kUnavailable;
  if (state == "40001" || state == "40P01") return StatusCode::kUnavailable;
  if (state.starts_with("53")) return StatusCode::kResourceExhausted;
  if (state == "XX001" || state == "XX002") return StatusCode::kDataLoss;
  if (state == "42501") return StatusCode::kFailedPrecondition;
  return StatusCode::kInternal;
}

std::string RedactUri(std::string_view uri) {
  std::string out(uri);
  // postgresql://user:secret@host -> postgresql://user:***@host
  const size_t scheme = out.find("://");
  if (scheme != std::string::npos) {
    const size_t start = scheme + 3;
    const size_t at = out.find('@', start);
    const size_t slash = out.find('/', start);
    if (at != std::string::npos && (slash == std::string::npos || at < slash)) {
      const size_t colon = out.find(':', start);
      if (colon != std::string::npos && colon < at) out.replace(colon + 1, at - colon - 1, "***");
    }
  }
  // ...?password=secret&... -> password=***
  for (size_t p = out.find("password="); p != std::string::npos; p = out.find("password=", p + 1)) {
    const size_t value = p + std::strlen("password=");
    const size_t end = out.find('&', value);
    out.replace(value, (end == std::string::npos ? out.size() : end) - value, "***");
  }
  return out;
}

// ---- Rows ----

int64_t PgRow::Int(int col) const {
  if (IsNull(col)) return 0;
  const char* v = PQgetvalue(res_, row_, col);
  switch (PQgetlength(res_, row_, col)) {
    case 8: {
      uint32_t hi = 0, lo = 0;
      std::memcpy(&hi, v, 4);
      std::memcpy(&lo, v + 4, 4);
      return static_cast<int64_t>((uint64_t{ntohl(hi)} << 32) | ntohl(lo));
    }
    case 4: {
      uint32_t n = 0;
      std::memcpy(&n, v, 4);
      return static_cast<int32_t>(ntohl(n));
    }
    case 2: {
      uint16_t n = 0;
      std::memcpy(&n, v, 2);
      return static_cast<int16_t>(ntohs(n));
    }
    case 1:
      return static_cast<unsigned char>(v[0]);
    default:
      return 0;
  }
}

std::string_view PgRow::Text(int col) const {
  if (IsNull(col)) return {};
  return {PQgetvalue(res_, row_, col), static_cast<size_t>(PQgetlength(res_, row_, col))};
}

// ---- Connection ----

StatusOr<std::unique_ptr<PgConnection>> PgConnection::Connect(const std::string& uri) {
  // Earlier keywords are defaults the URI (expanded from dbname) may override.
  const char* keywords[] = {"connect_timeout", "fallback_application_name", "dbname", nullptr};
  const char* values[] = {"5", "robotteam", uri.c_str(), nullptr};
  PGconn* conn = PQconnectdbParams(keywords, values, /*expand_dbname=*/1);
  if (conn == nullptr) {
    return Status::ResourceExhausted("connect to " + RedactUri(uri) + ": out of memory");
  }
  if (PQstatus(conn) != CONNECTION_OK) {
    std::string reason = OneLine(PQerrorMessage(conn));
    PQfinish(conn);
    return Status::Unavailable("connect to " + RedactUri(uri) + ": " + reason);
  }
  PQsetNoticeProcessor(conn, IgnoreNotice, nullptr);
  auto c = std::unique_ptr<PgConnection>(new PgConnection(conn));
  // UTC and UTF-8 whatever the server's defaults; times are stored as Unix ms anyway.
  RT_RETURN_IF_ERROR(c->Exec("SET client_encoding = 'UTF8'; SET TIME ZONE 'UTC'",
                             "connect to " + RedactUri(uri) + ": session settings"));
  return c;
}

Status PgConnection::Error(const PGresult* res, std::string_view op) {
  std::string message(op);
  message += ": ";
  const char* state = res != nullptr ? PQresultErrorField(res, PG_DIAG_SQLSTATE) : nullptr;
  last_sqlstate_ = state != nullptr ? state : "";
  const char* primary = res != nullptr ? PQresultErrorField(res, PG_DIAG_MESSAGE_PRIMARY) : nullptr;
  if (primary != nullptr) {
    message += primary;
  } else {
    std::string text = OneLine(PQerrorMessage(conn_));
    message += text.empty() ? "the connection to the database was lost" : text;
  }
  StatusCode code = CodeForSqlState(state != nullptr ? state : "");
  if (Lost()) code = StatusCode::kUnavailable;
  return Status(code, std::move(message));
}

Status PgConnection::Exec(std::string_view sql, std::string_view op) {
  PGresult* res = PQexec(conn_, std::string(sql).c_str());
  const ExecStatusType st = res != nullptr ? PQresultStatus(res) : PGRES_FATAL_ERROR;
  Status s = (st == PGRES_COMMAND_OK || st == PGRES_TUPLES_OK) ? Status::Ok() : Error(res, op);
  PQclear(res);
  return s;
}

namespace {

// A statement's parameters as libpq takes them: binary, with their types. Holds the big-endian
// BIGINTs, so it must outlive the call that sends them (libpq copies the values at once).
struct BoundParams {
  explicit BoundParams(const std::vector<PgParam>& params)
      : types(params.size()),
        values(params.size()),
        lengths(params.size()),
        formats(params.size(), 1),
        numbers(params.size()) {
    for (size_t i = 0; i < params.size(); ++i) {
      const PgParam& p = params[i];
      switch (p.kind) {
        case PgParam::kInt: {
          const auto u = static_cast<uint64_t>(p.number);
          const uint32_t hi = htonl(static_cast<uint32_t>(u >> 32));
          const uint32_t lo = htonl(static_cast<uint32_t>(u & 0xFFFFFFFFu));
          std::memcpy(reinterpret_cast<char*>(&numbers[i]), &hi, 4);
          std::memcpy(reinterpret_cast<char*>(&numbers[i]) + 4, &lo, 4);
          types[i] = kInt8Oid;
          values[i] = reinterpret_cast<const char*>(&numbers[i]);
          lengths[i] = 8;
          break;
        }
        case PgParam::kText:
        case PgParam::kBytes:
          types[i] = p.kind == PgParam::kText ? kTextOid : kByteaOid;
          // A non-null pointer even for "": a null one would be SQL NULL.
          values[i] = p.bytes.data() != nullptr ? p.bytes.data() : "";
          lengths[i] = static_cast<int>(p.bytes.size());
          break;
        case PgParam::kNull:
          types[i] = 0;
          values[i] = nullptr;
          break;
      }
    }
  }
  int count() const { return static_cast<int>(types.size()); }

  std::vector<Oid> types;
  std::vector<const char*> values;
  std::vector<int> lengths, formats;
  std::vector<uint64_t> numbers;
};

// The prepared-statement cache's key: the text and the parameters' types.
std::string PreparedKey(std::string_view sql, const std::vector<Oid>& types) {
  std::string key(sql);
  key += '\0';
  key.append(reinterpret_cast<const char*>(types.data()), types.size() * sizeof(Oid));
  return key;
}

bool Succeeded(const PGresult* res) {
  const ExecStatusType st = res != nullptr ? PQresultStatus(res) : PGRES_FATAL_ERROR;
  return st == PGRES_COMMAND_OK || st == PGRES_TUPLES_OK;
}

Status NotRun(std::string_view op) {
  return Status::Aborted(std::string(op) +
                         ": not run: an earlier statement of its pipeline failed");
}

// One queued command's result in pipeline mode: libpq gives its result(s) and then a null (none
// after a Sync's). The first; null when the connection gave none.
PGresult* TakeResult(PGconn* conn) {
  PGresult* first = PQgetResult(conn);
  if (first == nullptr || PQresultStatus(first) == PGRES_PIPELINE_SYNC) return first;
  while (PGresult* more = PQgetResult(conn)) PQclear(more);
  return first;
}

}  // namespace

const std::string* PgConnection::PreparedName(const std::string& key) const {
  auto it = prepared_.find(key);
  return it != prepared_.end() ? &it->second : nullptr;
}

StatusOr<PgResult> PgConnection::Query(std::string_view sql, const std::vector<PgParam>& params,
                                       std::string_view op) {
  const BoundParams b(params);
  std::string key = PreparedKey(sql, b.types);
  const std::string* name = PreparedName(key);
  if (name == nullptr) {
    std::string fresh = "rt" + std::to_string(prepared_.size() + 1);
    PGresult* res =
        PQprepare(conn_, fresh.c_str(), std::string(sql).c_str(), b.count(), b.types.data());
    if (!Succeeded(res)) {
      Status s = Error(res, op);
      PQclear(res);
      return s;
    }
    PQclear(res);
    name = &prepared_.emplace(std::move(key), std::move(fresh)).first->second;
  }
  PGresult* res = PQexecPrepared(conn_, name->c_str(), b.count(), b.values.data(), b.lengths.data(),
                                 b.formats.data(), /*resultFormat=*/1);
  if (!Succeeded(res)) {
    Status s = Error(res, op);
    PQclear(res);
    return s;
  }
  return PgResult(res);
}

PgConnection::PipelineResult PgConnection::Pipeline(const std::vector<PgStatement>& statements) {
  PipelineResult out;
  out.results.reserve(statements.size());
  // A Sync per chunk bounds what is in flight, so that neither side's socket buffer fills while
  // the other is not reading (libpq's blocking mode would then wait for ever).
  for (size_t begin = 0; begin < statements.size(); begin += kPipelineChunk) {
    const size_t end = std::min(statements.size(), begin + kPipelineChunk);
    if (out.failed >= 0) {
      for (size_t i = begin; i < end; ++i) out.results.push_back(NotRun(statements[i].op));
      continue;
    }
    PipelineChunk(statements, begin, end, &out);
  }
  return out;
}

void PgConnection::PipelineChunk(const std::vector<PgStatement>& statements, size_t begin,
                                 size_t end, PipelineResult* out) {
  // The connection broke while sending, or its results came out of step: the statements from
  // `at` on fail, the first with the connection's error. It is not used again.
  auto give_up = [&](size_t at) {
    broken_ = true;
    while (out->results.size() < end) {
      const size_t i = out->results.size();
      if (i == at && out->failed < 0) {
        out->failed = static_cast<int>(i);
        out->results.push_back(Error(nullptr, statements[i].op));  // UNAVAILABLE
      } else {
        out->results.push_back(NotRun(statements[i].op));
      }
    }
  };
  if (PQenterPipelineMode(conn_) != 1) return give_up(begin);

  // Send. A statement new to this connection is prepared first (once, even when it recurs in
  // the chunk: the server parses it before it binds the later ones).
  std::unordered_map<std::string, std::string> preparing;
  std::vector<std::string> prepare_keys(end - begin);  // non-empty: a prepare precedes it
  for (size_t i = begin; i < end; ++i) {
    const PgStatement& st = statements[i];
    const BoundParams b(st.params);
    std::string key = PreparedKey(st.sql, b.types);
    std::string name;
    if (const std::string* known = PreparedName(key)) {
      name = *known;
    } else if (auto it = preparing.find(key); it != preparing.end()) {
      name = it->second;
    } else {
      name = "rt" + std::to_string(prepared_.size() + preparing.size() + 1);
      if (PQsendPrepare(conn_, name.c_str(), std::string(st.sql).c_str(), b.count(),
                        b.types.data()) != 1) {
        return give_up(begin);
      }
      preparing.emplace(key, name);
      prepare_keys[i - begin] = std::move(key);
    }
    if (PQsendQueryPrepared(conn_, name.c_str(), b.count(), b.values.data(), b.lengths.data(),
                            b.formats.data(), /*resultFormat=*/1) != 1) {
      return give_up(begin);
    }
  }
  if (PQpipelineSync(conn_) != 1) return give_up(begin);

  // Read, in the order sent.
  for (size_t i = begin; i < end; ++i) {
    const PgStatement& st = statements[i];
    Status prepare_status;
    if (const std::string& key = prepare_keys[i - begin]; !key.empty()) {
      PGresult* res = TakeResult(conn_);
      if (res == nullptr) return give_up(i);
      if (PQresultStatus(res) == PGRES_COMMAND_OK) {
        prepared_.emplace(key, preparing[key]);
      } else if (PQresultStatus(res) == PGRES_PIPELINE_ABORTED) {
        prepare_status = NotRun(st.op);
      } else {
        prepare_status = Error(res, st.op);
      }
      PQclear(res);
    }
    PGresult* res = TakeResult(conn_);
    if (res == nullptr) return give_up(i);
    if (Succeeded(res)) {
      out->results.push_back(PgResult(res));
      continue;
    }
    if (PQresultStatus(res) == PGRES_PIPELINE_ABORTED) {
      // Skipped after an earlier failure, or its own prepare failed (then that is its error).
      out->results.push_back(prepare_status.ok() || prepare_status.code() == StatusCode::kAborted
                                 ? NotRun(st.op)
                                 : prepare_status);
      if (!prepare_status.ok() && prepare_status.code() != StatusCode::kAborted &&
          out->failed < 0) {
        out->failed = static_cast<int>(i);
      }
    } else {
      out->results.push_back(Error(res, st.op));
      if (out->failed < 0) out->failed = static_cast<int>(i);
    }
    PQclear(res);
  }
  PGresult* sync = TakeResult(conn_);
  const bool in_step = sync != nullptr && PQresultStatus(sync) == PGRES_PIPELINE_SYNC;
  PQclear(sync);
  if (!in_step || PQexitPipelineMode(conn_) != 1) broken_ = true;
}

StatusOr<PgResult> PgConnection::Query(const Sql& sql, std::string_view op) {
  std::string text;
  text.reserve(sql.text().size() + 16);
  int next = 1;
  for (char c : sql.text()) {
    if (c == '?') {
      text += '$';
      text += std::to_string(next++);
    } else {
      text += c;
    }
  }
  std::vector<PgParam> params;
  params.reserve(sql.values().size());
  for (const Sql::Value& v : sql.values()) {
    if (const auto* n = std::get_if<int64_t>(&v)) {
      params.push_back(PgParam::Int(*n));
    } else {
      params.push_back(PgParam::Text(std::get<std::string>(v)));
    }
  }
  const BoundParams b(params);
  PGresult* res = PQexecParams(conn_, text.c_str(), b.count(), b.types.data(), b.values.data(),
                               b.lengths.data(), b.formats.data(), /*resultFormat=*/1);
  if (!Succeeded(res)) {
    Status s = Error(res, op);
    PQclear(res);
    return s;
  }
  return PgResult(res);
}

bool PgConnection::Reusable() const {
  return !broken_ && !Lost() && PQtransactionStatus(conn_) == PQTRANS_IDLE;
}

// ---- Transaction ----

StatusOr<PgTransaction> PgTransaction::Begin(PgConnection& conn, Kind kind) {
  RT_RETURN_IF_ERROR(
      conn.Exec(kind == kWrite ? "BEGIN" : "BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY",
                "begin transaction"));
  return PgTransaction(&conn);
}

PgTransaction::~PgTransaction() {
  if (conn_ != nullptr && !conn_->Lost()) (void)conn_->Exec("ROLLBACK", "rollback");
}

Status PgTransaction::Commit() {
  PgConnection* conn = conn_;
  conn_ = nullptr;
  return conn->Exec("COMMIT", "commit");
}

}  // namespace robotteam::storage::internal
