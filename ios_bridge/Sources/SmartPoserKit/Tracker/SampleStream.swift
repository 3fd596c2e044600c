/// The `AsyncStream` a sample source (`MotionSource`, `UWBSource`, `WatchLinkReceiver`) hands out as
/// `samples`: one at a time (opening a new one finishes the previous), bounded (the newest `capacity` samples
/// kept when the consumer is slow, the dropped counted), and the end of its consumer (cancelled, or the stream
/// released) runs `onEnd`, which stops the source. Closing it (the source was stopped) finishes the stream
/// without running `onEnd`.
final class SampleStream<Element: Sendable>: Sendable {
    private struct State {
        var current: (id: Int, continuation: AsyncStream<Element>.Continuation)?
        var lastID = 0
        var dropped = 0
    }

    let capacity: Int
    private let state = Locked(State())

    init(capacity: Int = StreamLimits.sampleBuffer) { self.capacity = max(1, capacity) }

    /// A new stream; the previous one, if any, finishes. `onEnd` runs once, when this stream's consumer goes away.
    func open(onEnd: @escaping @Sendable () -> Void) -> AsyncStream<Element> {
        let (stream, continuation) = AsyncStream.makeStream(of: Element.self, bufferingPolicy: .bufferingNewest(capacity))
        let (id, previous) = state.withLock { s in
            s.lastID += 1
            let previous = s.current?.continuation
            s.current = (s.lastID, continuation)
            return (s.lastID, previous)
        }
        // outside the lock: finishing runs the previous stream's termination handler, which takes it
        previous?.finish()
        continuation.onTermination = { [state] _ in
            let mine = state.withLock { s in
                guard s.current?.id == id else { return false }  // replaced or closed: not an end of consumption
                s.current = nil
                return true
            }
            if mine { onEnd() }
        }
        return stream
    }

    /// Hand one sample to the open stream, if any; one that pushes out the oldest buffered sample is counted.
    func yield(_ element: Element) {
        guard let continuation = state.withLock({ $0.current?.continuation }) else { return }
        if case .dropped = continuation.yield(element) { state.withLock { $0.dropped += 1 } }
    }

    /// Finish the open stream (its consumer sees the end); `onEnd` does not run.
    func close() {
        let continuation = state.withLock { s in
            defer { s.current = nil }
            return s.current?.continuation
        }
        continuation?.finish()
    }

    /// True while a stream is open and its consumer has not gone away.
    var isOpen: Bool { state.withLock { $0.current != nil } }

    /// Samples dropped because a consumer was slow, over every stream opened.
    var dropped: Int { state.withLock { $0.dropped } }
}
