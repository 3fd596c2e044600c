import Foundation

/// A Sendable value behind a lock, for the few places state is shared by threads outside an actor: the Apple
/// sources' callbacks (Core Motion's queue, the frameworks' delegate queues) and the tracker's nonisolated
/// entry points. `Mutex` (Synchronization) does the same but needs iOS 18 / macOS 15 / watchOS 11, and the
/// package supports iOS 16.
final class Locked<Value: Sendable>: @unchecked Sendable {
    // @unchecked Sendable, and why it is safe: `value` is read and written only inside `withLock`, while
    // `lock` is held, so no two threads touch it at once; `Value` is Sendable, so what `withLock` returns may
    // cross threads.
    private let lock = NSLock()
    private var value: Value

    init(_ value: Value) { self.value = value }

    /// Run `body` on the value with the lock held; `body` must not call back into this lock.
    func withLock<R>(_ body: (inout Value) throws -> R) rethrows -> R {
        lock.lock()
        defer { lock.unlock() }
        return try body(&value)
    }

    /// A copy of the value.
    var current: Value { withLock { $0 } }
}
