// Test helper: records a TeamExecutor's events and counts them by kind.
//
//   Recorder rec;
//   rec.Attach(team);
//   ... run the team ...
//   EXPECT_EQ(rec.Count(EventKind::kPlaced), 6);
#pragma once

#include <algorithm>
#include <vector>

#include "core/robots/team.h"

namespace robotteam::robots::testing {

struct Recorder {
  std::vector<TeamEvent> events;
  void Attach(TeamExecutor& t) {
    t.SetEventSink([this](const TeamEvent& e) { events.push_back(e); });
  }
  int Count(EventKind k) const {
    return static_cast<int>(std::count_if(events.begin(), events.end(),
                                          [k](const TeamEvent& e) { return e.kind == k; }));
  }
  // Blocks of `type` that RESTOCKED events added (added) or took away (!added).
  int Restocked(int type, bool added) const {
    int n = 0;
    for (const TeamEvent& e : events) {
      if (e.kind != EventKind::kRestocked) continue;
      const int c = e.counts.at(static_cast<size_t>(type));
      n += added ? std::max(c, 0) : std::max(-c, 0);
    }
    return n;
  }
};

}  // namespace robotteam::robots::testing
