// The epoch domain behind the lock-free session table (service/read_epoch.h):
// a retired object is reported safe to free only once every reader that
// could have seen it has left its section, and never waits for readers that
// entered after it was unlinked.
#include "service/read_epoch.h"

#include <gtest/gtest.h>

#include <atomic>
#include <future>
#include <thread>

#include "service/session_table.h"

namespace pn4d::service {
namespace {

TEST(ReadEpochTest, ARetiredTagWaitsForEarlierReadersOnly) {
  std::promise<void> inside;
  std::promise<void> leave;
  std::shared_future<void> may_leave = leave.get_future().share();
  std::thread reader([&] {
    EpochReadSection read;
    inside.set_value();
    may_leave.wait();
  });
  inside.get_future().wait();
  const uint64_t tag = EpochRetireTag();
  EXPECT_FALSE(EpochPassed(tag)) << "a reader inside since before the tag";
  // A reader that enters after the tag does not hold it back.
  std::thread later([&] {
    EpochReadSection read;
    EXPECT_FALSE(EpochPassed(tag));  // the first reader is still inside
  });
  later.join();
  leave.set_value();
  reader.join();
  EXPECT_TRUE(EpochPassed(tag));
  EpochWaitPassed(tag);  // returns at once
}

TEST(ReadEpochTest, SectionsNestAndOnlyTheOutermostCounts) {
  std::promise<void> inner_done;
  std::promise<void> leave;
  std::shared_future<void> may_leave = leave.get_future().share();
  std::thread reader([&] {
    EpochReadSection outer;
    { EpochReadSection inner; }
    inner_done.set_value();
    may_leave.wait();
  });
  inner_done.get_future().wait();
  const uint64_t tag = EpochRetireTag();
  EXPECT_FALSE(EpochPassed(tag)) << "leaving the inner section left the outer one too";
  leave.set_value();
  reader.join();
  EXPECT_TRUE(EpochPassed(tag));
}

TEST(SessionTableTest, RetiredMapsAreFreedOnceReadersLeave) {
  SessionTable table;
  std::promise<const SessionTable::Map*> seen;
  std::promise<void> leave;
  std::shared_future<void> may_leave = leave.get_future().share();
  std::thread reader([&] {
    EpochReadSection read;
    seen.set_value(&table.Read());
    may_leave.wait();
  });
  const SessionTable::Map* old = seen.get_future().get();
  {
    auto lock = table.LockWriters();
    table.Publish(SessionTable::Map{});
    table.Publish(SessionTable::Map{});
  }
  EXPECT_NE(&table.Read(), old);
  EXPECT_EQ(table.retired_maps(), 2u) << "freed a map a reader may still hold";
  leave.set_value();
  reader.join();
  table.WaitForReaders();
  EXPECT_EQ(table.retired_maps(), 0u);
}

}  // namespace
}  // namespace pn4d::service
