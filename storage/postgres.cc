#include "storage/postgres.h"

#include <arpa/inet.h>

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

StatusOr<PgResult> PgConnection::Query(std::string_view sql, const std::vector<PgParam>& params,
                                       std::string_view op) {
  const size_t n = params.size();
  std::vector<Oid> types(n);
  std::vector<const char*> values(n);
  std::vector<int> lengths(n), formats(n, 1);
  std::vector<uint64_t> numbers(n);  // big-endian BIGINTs, alive until the call returns
  for (size_t i = 0; i < n; ++i) {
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
  PGresult* res = PQexecParams(conn_, std::string(sql).c_str(), static_cast<int>(n), types.data(),
                               values.data(), lengths.data(), formats.data(), /*resultFormat=*/1);
  const ExecStatusType st = res != nullptr ? PQresultStatus(res) : PGRES_FATAL_ERROR;
  if (st != PGRES_COMMAND_OK && st != PGRES_TUPLES_OK) {
    Status s = Error(res, op);
    PQclear(res);
    return s;
  }
  return PgResult(res);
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
  return Query(text, params, op);
}

bool PgConnection::Reusable() const {
  return !Lost() && PQtransactionStatus(conn_) == PQTRANS_IDLE;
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
